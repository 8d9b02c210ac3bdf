#!/usr/bin/env python3
"""Replay the detections of a colro run in Stone Soup's GNN tracker and
compare GOSPA (docs/stonesoup.md).

    python3 tools/stonesoup_replay.py RUN_DIR [RUN_DIR ...] [--json OUT]

A run directory is what `colro run ... --out RUN_DIR` writes: truth.jsonl,
agent-<i>.jsonl, launch.toml, summary.json (docs/traces.md). For each run
this script

* builds one Stone Soup `Detection` per detection agent <i> used at step k
  (its `fused` records: z, and R as a `LinearGaussian` measurement model),
  timestamp k·dt, and a `GroundTruthPath` per target from truth.jsonl;
* runs the Stone Soup components that match colro's tracker
  (colro/src/tracker.rs): `KalmanPredictor` over a
  `CombinedLinearGaussianTransitionModel` of two `ConstantAcceleration`
  (checked against colro's F and Q, colro/src/model.rs), `KalmanUpdater`
  (Joseph form, as colro's), `DistanceHypothesiser` with
  `SquaredMahalanobis` gated at colro's χ²₂ gate, `GNNWith2DAssignment`,
  `SimpleMeasurementInitiator` (colro's first estimate). Stone Soup has no
  log-likelihood-ratio track score nor colro's track merging, so the
  confirmation, deletion and merge rules of colro are written here around
  those components ("replica");
* runs, for reference, Stone Soup's own `MultiTargetTracker` with its stock
  management (`MultiMeasurementInitiator`, 2 updates to confirm,
  `UpdateTimeStepsDeleter`) on the same detections and models ("stock");
* computes Stone Soup's `GOSPAMetric` (c = 100 m, p = 2, α = 2) per step
  between the true positions and the confirmed tracks' positions, averaged
  over the steps, for the replica, the stock tracker and colro's own
  confirmed tracks (its trace's `tracks`), and prints them beside colro's
  summary.json figure (agents[i].gospa.mean_m).

Needs `pip install stonesoup numpy`.
"""

import argparse
import datetime
import json
import math
import statistics
import sys
import tomllib
from pathlib import Path

import numpy as np
from stonesoup.dataassociator.neighbour import GNNWith2DAssignment
from stonesoup.deleter.time import UpdateTimeStepsDeleter
from stonesoup.hypothesiser.distance import DistanceHypothesiser
from stonesoup.initiator.simple import MultiMeasurementInitiator, SimpleMeasurementInitiator
from stonesoup.measures import SquaredMahalanobis
from stonesoup.metricgenerator.ospametric import GOSPAMetric
from stonesoup.models.measurement.linear import LinearGaussian
from stonesoup.models.transition.linear import (
    CombinedLinearGaussianTransitionModel,
    ConstantAcceleration,
    ConstantVelocity,
)
from stonesoup.predictor.kalman import KalmanPredictor
from stonesoup.tracker.simple import MultiTargetTracker
from stonesoup.types.detection import Detection
from stonesoup.types.groundtruth import GroundTruthPath, GroundTruthState
from stonesoup.types.state import GaussianState, State
from stonesoup.updater.kalman import KalmanUpdater

# colro/src/gospa.rs: C, P. colro/src/tracker.rs: SCORE_CONFIRM,
# SCORE_DELETE, MERGE_CONFIRMED, LEAST_CLUTTER. colro/src/config.rs:
# GATE_PROBABILITY, CONFIRM_HITS, CONFIRM_STEPS, FilterCfg defaults.
GOSPA_C, GOSPA_P = 100.0, 2.0
SCORE_CONFIRM = math.log(0.99 / 0.01)
SCORE_DELETE = -SCORE_CONFIRM
MERGE_CONFIRMED = 1.0
LEAST_CLUTTER = 1e-9
GATE_PROBABILITY = 0.999
CONFIRM_HITS, CONFIRM_STEPS = 2, 3
INIT_VELOCITY_SD, INIT_ACCELERATION_SD = 30.0, 1.0

T0 = datetime.datetime(2000, 1, 1)


def jsonl(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


# ---------------------------------------------------------------------------
# Models
# ---------------------------------------------------------------------------


class Models:
    """colro's models in Stone Soup form, from a run's launch.toml.

    colro's state is interleaved by axis, [px, py, vx, vy, ax, ay]; a Stone
    Soup CombinedLinearGaussianTransitionModel stacks its per-axis models,
    [px, vx, ax, py, vy, ay]. `perm` maps one to the other: Stone Soup state
    i is colro state perm[i]. Positions are Stone Soup dims `pos` = (0, 3)
    (ca) or (0, 2) (cv), colro's (0, 1).
    """

    def __init__(self, launch):
        self.dt = float(launch["dt"])
        tm = launch.get("target-model", {})
        self.kind = tm.get("kind", "ca")
        self.q = float(tm["q"])
        if self.kind == "ca":
            axis = ConstantAcceleration(noise_diff_coeff=self.q)
            self.perm = [0, 2, 4, 1, 3, 5]
            self.pos = (0, 3)
        elif self.kind == "cv":
            axis = ConstantVelocity(noise_diff_coeff=self.q)
            self.perm = [0, 2, 1, 3]
            self.pos = (0, 2)
        else:
            raise SystemExit(f"target-model kind {self.kind!r}: only ca and cv are replayed")
        self.transition = CombinedLinearGaussianTransitionModel([axis, axis])
        self.ndim = len(self.perm)

        s = launch.get("sensor", {})
        radius = s.get("clutter-radius", s.get("max-range"))
        per_scan = float(s.get("clutter-per-scan", 0.0))
        self.clutter_density = (
            per_scan / (math.pi * radius * radius) if radius and per_scan > 0 else 0.0
        )
        self.pd0 = float(s.get("detection-probability", 1.0))
        self.max_range = s.get("max-range")
        self.half_range = s.get("detection-half-range")

        t = launch.get("tracker", {})
        if t.get("association", "gnn") != "gnn":
            raise SystemExit("tracker.association is not gnn: only GNN runs are replayed")
        if s.get("association") != "unknown":
            raise SystemExit("sensor.association is not unknown: no tracker to replay")
        self.pg = float(t.get("gate-probability", GATE_PROBABILITY))
        self.gate = -2.0 * math.log(1.0 - self.pg)
        self.management = t.get("management", "score")
        self.confirm = (
            int(t.get("confirm-hits", CONFIRM_HITS)),
            int(t.get("confirm-steps", CONFIRM_STEPS)),
        )
        self.delete_after = int(t["delete-after"])

        f = launch.get("filter", {})
        sv = float(f.get("init-velocity-sd", INIT_VELOCITY_SD)) ** 2
        sa = float(f.get("init-acceleration-sd", INIT_ACCELERATION_SD)) ** 2
        # colro/src/step/agent.rs `initial`: position and its covariance from
        # the detection (z, R), velocity N(0, sv I), acceleration N(0, sa I)
        # (0 with cv). SimpleMeasurementInitiator overwrites the position
        # dims of this prior with z and R.
        colro_diag = [0.0, 0.0, sv, sv, sa, sa][: self.ndim]
        self.prior = GaussianState(
            np.zeros((self.ndim, 1)),
            np.diag([colro_diag[c] for c in self.perm]),
            timestamp=T0,
        )

    def colro_f_q(self):
        """colro's F and Q (colro/src/model.rs), in colro's interleaved order."""
        t = self.dt
        if self.kind == "ca":
            f = np.array([[1, t, t * t / 2], [0, 1, t], [0, 0, 1]])
            q = self.q * np.array(
                [
                    [t**5 / 20, t**4 / 8, t**3 / 6],
                    [t**4 / 8, t**3 / 3, t**2 / 2],
                    [t**3 / 6, t**2 / 2, t],
                ]
            )
            n = 3
        else:
            f = np.array([[1, t], [0, 1]])
            q = self.q * np.array([[t**3 / 3, t**2 / 2], [t**2 / 2, t]])
            n = 2
        big_f, big_q = np.zeros((2 * n, 2 * n)), np.zeros((2 * n, 2 * n))
        for axis in range(2):
            for i in range(n):
                for j in range(n):
                    big_f[2 * i + axis, 2 * j + axis] = f[i, j]
                    big_q[2 * i + axis, 2 * j + axis] = q[i, j]
        return big_f, big_q

    def check_against_colro(self):
        """Max |Stone Soup − colro| over F and over Q, in one ordering."""
        dt = datetime.timedelta(seconds=self.dt)
        f_ss = self.transition.matrix(time_interval=dt)
        q_ss = self.transition.covar(time_interval=dt)
        f_c, q_c = self.colro_f_q()
        p = np.array(self.perm)
        f_c, q_c = f_c[np.ix_(p, p)], q_c[np.ix_(p, p)]
        return float(np.abs(f_ss - f_c).max()), float(np.abs(q_ss - q_c).max())

    def detection_probability(self, sensor, target):
        """colro/src/sensor.rs `detection_probability`."""
        d = math.dist(sensor, target)
        if self.max_range is not None and d > self.max_range:
            return 0.0
        if self.half_range is None:
            return self.pd0
        x = d / self.half_range
        return self.pd0 * math.exp(-x * x * math.log(2.0))


# ---------------------------------------------------------------------------
# A run's traces as Stone Soup objects
# ---------------------------------------------------------------------------


def timestamp(k, dt):
    return T0 + datetime.timedelta(seconds=k * dt)


def detections_of(record, models):
    """A run's detections at one step, as Stone Soup Detections, grouped in
    scans by sender in the order colro fused them. Each carries its
    `fused` record in metadata."""
    when = timestamp(record["k"], models.dt)
    scans = []
    for f in record["fused"]:
        r = np.array(f["R"], dtype=float).reshape(2, 2)
        det = Detection(
            np.array([[f["z"][0]], [f["z"][1]]]),
            timestamp=when,
            measurement_model=LinearGaussian(
                ndim_state=models.ndim, mapping=models.pos, noise_covar=r
            ),
            metadata={"sender": f["sender"], "colro_target": f["target"]},
        )
        if not scans or scans[-1][0] != f["sender"]:
            scans.append((f["sender"], []))
        scans[-1][1].append(det)
    return when, scans


def ground_truth_paths(truth, models):
    """One GroundTruthPath per target id, states in Stone Soup's order."""
    paths = {}
    for t in truth:
        for x in t["targets"]:
            state = np.array(x["state"], dtype=float)[models.perm]
            path = paths.setdefault(x["id"], GroundTruthPath(id=x["id"]))
            path.append(GroundTruthState(state.reshape(-1, 1), timestamp=timestamp(t["k"], models.dt)))
    return paths


def truth_positions(paths, pos):
    """{timestamp: [(x, y) of every target there]} from the paths."""
    out = {}
    for path in paths.values():
        for s in path:
            out.setdefault(s.timestamp, []).append(tuple(s.state_vector[list(pos), 0].astype(float)))
    return out


# ---------------------------------------------------------------------------
# The replica: Stone Soup components, colro's track management
# ---------------------------------------------------------------------------


class Managed:
    """A Stone Soup Track and colro's bookkeeping of it (tracker.rs Track)."""

    def __init__(self, tid, track):
        self.id = tid
        self.track = track
        self.status = "tentative"
        self.age = 0
        self.hits = 0
        self.quiet = 0
        self.hit = True
        self.score = 0.0
        self.best = 0.0

    def position(self, pos):
        return self.track.state_vector[list(pos), 0].astype(float)

    def position_cov(self, pos):
        c = self.track.covar
        return c[np.ix_(pos, pos)].astype(float)


class Replica:
    """colro's tracker (colro/src/tracker.rs, GNN) over Stone Soup parts."""

    def __init__(self, models):
        self.m = models
        self.predictor = KalmanPredictor(models.transition)
        self.updater = KalmanUpdater(
            measurement_model=None, use_joseph_cov=True, force_symmetric_covariance=True
        )
        self.hypothesiser = DistanceHypothesiser(
            self.predictor,
            self.updater,
            measure=SquaredMahalanobis(state_covar_inv_cache_size=0),
            missed_distance=models.gate,
        )
        self.associator = GNNWith2DAssignment(self.hypothesiser)
        self.initiator = SimpleMeasurementInitiator(models.prior)
        self.tracks = []  # in colro's order: the order they started
        self.next_id = 0

    def scan(self, detections, when, own, sensor_at):
        """tracker.rs `Tracker::scan`, GNN. Returns {id(detection): track id}."""
        lam = max(self.m.clutter_density, LEAST_CLUTTER)
        by_track = {t.track: t for t in self.tracks}
        fate = {}
        if self.tracks:
            assoc = self.associator.associate(set(by_track), set(detections), when)
        else:
            assoc = {}
        for t in self.tracks:
            hyp = assoc[t.track]
            pred = hyp.prediction
            pd = self.m.detection_probability(
                sensor_at, pred.state_vector[list(self.m.pos), 0].astype(float)
            )
            if hyp:
                mp = hyp.measurement_prediction
                s = np.asarray(mp.covar, dtype=float)
                density = math.exp(-0.5 * float(hyp.distance)) / (
                    2.0 * math.pi * math.sqrt(np.linalg.det(s))
                )
                # colro adds ln(P_D N / λ), P_D at the detection (it was
                # in view); the miss below takes P_D at the prediction.
                z = np.asarray(hyp.measurement.state_vector, dtype=float).ravel()
                ratio = self.m.detection_probability(sensor_at, z) * density / lam
                t.score += math.log(ratio) if ratio > 0 else -math.inf
                t.track.append(self.updater.update(hyp))
                t.hit = True
                fate[id(hyp.measurement)] = t.id
            else:
                t.track.append(pred)
                if own:
                    t.score += math.log(1.0 - pd * self.m.pg)
        for det in detections:
            if id(det) in fate:
                continue
            (track,) = self.initiator.initiate({det}, when)
            t = Managed(self.next_id, track)
            self.next_id += 1
            self.tracks.append(t)
            fate[id(det)] = t.id
        return fate

    def merge(self):
        """tracker.rs `Tracker::merge`."""
        pos = self.m.pos
        i = 0
        while i < len(self.tracks):
            a = self.tracks[i]
            dup = False
            for j, b in enumerate(self.tracks):
                if j == i:
                    continue
                better = (b.status == "confirmed" and a.status == "tentative") or (
                    b.status == a.status and b.id < a.id
                )
                if not better:
                    continue
                d = a.position(pos) - b.position(pos)
                s = a.position_cov(pos) + b.position_cov(pos)
                det = np.linalg.det(s)
                if det <= 0:
                    continue
                d2 = float(d @ np.linalg.solve(s, d))
                within = self.m.gate if a.status == "tentative" else MERGE_CONFIRMED
                if d2 <= within:
                    dup = True
                    break
            if dup:
                self.tracks.pop(i)
            else:
                i += 1

    def conclude(self):
        """tracker.rs `Tracker::conclude`: merge, count, confirm, delete."""
        self.merge()
        m, n = self.m.confirm
        kept = []
        for t in self.tracks:
            t.age += 1
            if t.hit:
                t.quiet = 0
                if t.age <= n:
                    t.hits += 1
            else:
                t.quiet += 1
            t.hit = False
            t.best = max(t.best, t.score)
            quiet = t.quiet >= self.m.delete_after
            delete = False
            if self.m.management == "m-of-n":
                if t.status == "tentative":
                    if t.hits >= m:
                        t.status = "confirmed"
                    else:
                        delete = t.hits + max(n - t.age, 0) < m
                else:
                    delete = quiet
            else:
                if t.status == "tentative":
                    if t.score >= SCORE_CONFIRM:
                        t.status = "confirmed"
                    else:
                        delete = t.score <= SCORE_DELETE
                else:
                    delete = quiet or t.best - t.score >= SCORE_CONFIRM - SCORE_DELETE
            if not delete:
                kept.append(t)
        self.tracks = kept

    def confirmed(self):
        return [t for t in self.tracks if t.status == "confirmed"]


def stock_tracker(models, min_points=2, hold=3):
    """Stone Soup's MultiTargetTracker with its own management: a track is
    held until `min_points` updates, its first included
    (MultiMeasurementInitiator; a held track is dropped after `hold` steps
    in a row without an update), and deleted after `delete-after` steps
    without an update (UpdateTimeStepsDeleter). Same predictor, updater,
    gate and GNN as the replica. The defaults are the count rule nearest
    colro's score in a clutter-free case: confirmed at its second
    detection, a tentative track dropped at its third miss in a row."""
    predictor = KalmanPredictor(models.transition)
    updater = KalmanUpdater(
        measurement_model=None, use_joseph_cov=True, force_symmetric_covariance=True
    )
    hypothesiser = DistanceHypothesiser(
        predictor,
        updater,
        measure=SquaredMahalanobis(state_covar_inv_cache_size=0),
        missed_distance=models.gate,
    )
    associator = GNNWith2DAssignment(hypothesiser)
    initiator = MultiMeasurementInitiator(
        prior_state=models.prior,
        deleter=UpdateTimeStepsDeleter(time_steps_since_update=hold),
        data_associator=associator,
        updater=updater,
        min_points=min_points,
    )
    return MultiTargetTracker(
        initiator=initiator,
        deleter=UpdateTimeStepsDeleter(time_steps_since_update=models.delete_after),
        detector=None,
        data_associator=associator,
        updater=updater,
    )


# ---------------------------------------------------------------------------
# GOSPA with Stone Soup's metric
# ---------------------------------------------------------------------------

METRIC = GOSPAMetric(c=GOSPA_C, p=GOSPA_P)


PARTS = ("distance", "localisation", "missed", "false")


def gospa(truth_xy, est_xy, when):
    """Stone Soup's GOSPA (α = 2) between two lists of positions at `when`:
    the distance (m) and its parts (m², adding up to the distance squared)."""
    if not truth_xy and not est_xy:
        return dict.fromkeys(PARTS, 0.0)
    ts = [State(np.array([[x], [y]]), timestamp=when) for x, y in truth_xy]
    es = [State(np.array([[x], [y]]), timestamp=when) for x, y in est_xy]
    metric, _ = METRIC.compute_gospa_metric(es, ts)
    return {k: float(metric.value[k]) for k in PARTS}


def mean_parts(per_step):
    """Each part averaged over the steps."""
    return {k: sum(g[k] for g in per_step) / len(per_step) for k in PARTS}


# ---------------------------------------------------------------------------
# One run
# ---------------------------------------------------------------------------


def replay(run, agent=0, stock_min_points=2, stock_hold=3):
    run = Path(run)
    launch = tomllib.loads((run / "launch.toml").read_text())
    models = Models(launch)
    f_err, q_err = models.check_against_colro()
    truth = jsonl(run / "truth.jsonl")
    records = jsonl(run / f"agent-{agent}.jsonl")
    summary = json.loads((run / "summary.json").read_text())
    paths = ground_truth_paths(truth, models)
    truth_at = truth_positions(paths, models.pos)
    positions = {}  # (sender, k) -> UAV position, for the detection probability
    for p in run.glob("agent-*.jsonl"):
        if p.name.count(".") != 1:
            continue
        sender = int(p.stem.split("-")[1])
        for r in records if sender == agent else jsonl(p):
            positions[(sender, r["k"])] = r["position"]

    # The predictor against colro's own numbers: each picture estimate after
    # step k-1 (targets[].mean, cov) predicted by Stone Soup to k, against
    # colro's prediction (targets[].prior_mean, prior_cov at k).
    predictor = KalmanPredictor(models.transition)
    perm = np.array(models.perm)
    pred_err = 0.0
    for prev, rec in zip(records, records[1:]):
        for a, b in zip(prev["targets"], rec["targets"]):
            if a["mean"] is None or b["prior_mean"] is None or rec["k"] != prev["k"] + 1:
                continue
            n = int(math.isqrt(len(a["cov"])))
            prior = GaussianState(
                np.array(a["mean"])[perm].reshape(-1, 1),
                np.array(a["cov"]).reshape(n, n)[np.ix_(perm, perm)],
                timestamp=timestamp(prev["k"], models.dt),
            )
            got = predictor.predict(prior, timestamp=timestamp(rec["k"], models.dt))
            want_m = np.array(b["prior_mean"])[perm]
            want_c = np.array(b["prior_cov"]).reshape(n, n)[np.ix_(perm, perm)]
            scale = max(1.0, float(np.abs(want_c).max()), float(np.abs(want_m).max()))
            err = max(
                float(np.abs(got.state_vector.ravel() - want_m).max()),
                float(np.abs(got.covar - want_c).max()),
            )
            pred_err = max(pred_err, err / scale)

    replica = Replica(models)
    stock = stock_tracker(models, stock_min_points, stock_hold)
    g_rep, g_stock, g_colro = [], [], []
    fate_diff = 0  # detections colro and the replica gave different tracks
    set_diff = 0  # steps whose confirmed sets (ids) differ
    max_mean_diff = 0.0  # m, over confirmed tracks of one id in both
    n_det = 0
    for rec in records:
        k = rec["k"]
        when, scans = detections_of(rec, models)
        truth_xy = truth_at.get(when, [])
        # The replica, scan by scan as colro fuses them (own scan first);
        # the hypothesiser predicts each track to `when`.
        for sender, dets in scans:
            own = sender == agent
            at = positions.get((sender, k), rec["position"])
            fate = replica.scan(dets, when, own, at)
            for d in dets:
                n_det += 1
                if fate[id(d)] != d.metadata["colro_target"]:
                    fate_diff += 1
        if not scans:
            replica.scan([], when, True, rec["position"])
        replica.conclude()
        conf = replica.confirmed()
        g_rep.append(gospa(truth_xy, [tuple(t.position(models.pos)) for t in conf], when))

        # The stock Stone Soup tracker, every scan of the step at once.
        all_dets = {d for _, dets in scans for d in dets}
        _, stock_tracks = stock.update_tracker(when, all_dets)
        g_stock.append(
            gospa(
                truth_xy,
                [tuple(t.state_vector[list(models.pos), 0].astype(float)) for t in stock_tracks],
                when,
            )
        )

        # colro's own confirmed tracks, from its trace.
        cc = [t for t in rec["tracks"] if t["status"] == "confirmed"]
        g_colro.append(gospa(truth_xy, [(t["mean"][0], t["mean"][1]) for t in cc], when))
        ids_c = sorted(t["id"] for t in cc)
        ids_r = sorted(t.id for t in conf)
        if ids_c != ids_r:
            set_diff += 1
        rep_by_id = {t.id: t for t in conf}
        for t in cc:
            if t["id"] in rep_by_id:
                d = math.dist(t["mean"][:2], rep_by_id[t["id"]].position(models.pos))
                max_mean_diff = max(max_mean_diff, d)

    colro_summary = summary["agents"][agent]["gospa"]["mean_m"]
    p_rep, p_stock, p_colro = mean_parts(g_rep), mean_parts(g_stock), mean_parts(g_colro)
    out = {
        "run": str(run),
        "seed": summary.get("seed"),
        "steps": len(records),
        "f_max_abs_diff": f_err,
        "q_max_abs_diff": q_err,
        "predictor_vs_colro_rel": pred_err,
        "gate": models.gate,
        "clutter_density": models.clutter_density,
        "colro_summary_gospa": colro_summary,
        "colro_trace_gospa_stonesoup_metric": p_colro["distance"],
        "stonesoup_replica_gospa": p_rep["distance"],
        "stonesoup_stock_gospa": p_stock["distance"],
        "parts_m2": {
            "colro_summary": {
                k: summary["agents"][agent]["gospa"][f"{k}_m2"]
                for k in ("localisation", "missed", "false")
            },
            "colro_trace": p_colro,
            "replica": p_rep,
            "stock": p_stock,
        },
        "stock_rule": {"min_points": stock_min_points, "hold": stock_hold},
        "detections": n_det,
        "detections_assigned_differently": fate_diff,
        "steps_confirmed_sets_differ": set_diff,
        "max_confirmed_mean_diff_m": max_mean_diff,
    }
    out["ratio_colro_to_replica"] = colro_summary / out["stonesoup_replica_gospa"]
    out["ratio_colro_to_stock"] = colro_summary / out["stonesoup_stock_gospa"]
    out["metric_cross_check_rel"] = abs(
        out["colro_trace_gospa_stonesoup_metric"] - colro_summary
    ) / abs(colro_summary)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="colro run directories")
    ap.add_argument("--agent", type=int, default=0, help="whose detections (default 0)")
    ap.add_argument(
        "--stock-min-points",
        type=int,
        default=2,
        help="stock tracker: updates (the first included) that confirm a track (default 2)",
    )
    ap.add_argument(
        "--stock-hold",
        type=int,
        default=3,
        help="stock tracker: steps in a row without an update that drop a held track (default 3)",
    )
    ap.add_argument("--json", help="also write the per-run results here")
    a = ap.parse_args(argv)
    results = [replay(r, a.agent, a.stock_min_points, a.stock_hold) for r in a.runs]
    r0 = results[0]
    print(
        f"models: |F_stonesoup - F_colro|max {r0['f_max_abs_diff']:.3g}, "
        f"|Q_stonesoup - Q_colro|max {r0['q_max_abs_diff']:.3g}; gate d² ≤ {r0['gate']:.4f}; "
        f"clutter density {r0['clutter_density']:.4g} /m²"
    )
    print(
        "KalmanPredictor against colro's predictions in its traces: max relative difference "
        f"{max(r['predictor_vs_colro_rel'] for r in results):.1e}"
    )
    print(
        f"{'seed':>5} {'colro':>9} {'replica':>9} {'ratio':>7} {'stock':>9} {'ratio':>7}"
        f" {'colro(ss metric)':>17} {'rel diff':>9} {'dets≠':>6} {'steps≠':>6}"
    )
    for r in results:
        print(
            f"{r['seed']!s:>5} {r['colro_summary_gospa']:9.4f} {r['stonesoup_replica_gospa']:9.4f}"
            f" {r['ratio_colro_to_replica']:7.4f} {r['stonesoup_stock_gospa']:9.4f}"
            f" {r['ratio_colro_to_stock']:7.4f} {r['colro_trace_gospa_stonesoup_metric']:17.4f}"
            f" {r['metric_cross_check_rel']:9.1e} {r['detections_assigned_differently']:6d}"
            f" {r['steps_confirmed_sets_differ']:6d}"
        )
    print(
        f"replica against colro's trace: {sum(r['detections'] for r in results)} detections, "
        f"{sum(r['detections_assigned_differently'] for r in results)} given another track; "
        f"{sum(r['steps_confirmed_sets_differ'] for r in results)} steps with other confirmed "
        f"tracks; confirmed means at most "
        f"{max(r['max_confirmed_mean_diff_m'] for r in results):.1e} m apart"
    )
    if len(results) > 1:
        for key, name in [("ratio_colro_to_replica", "replica"), ("ratio_colro_to_stock", "stock")]:
            xs = [r[key] for r in results]
            print(
                f"colro / Stone Soup {name}: median {statistics.median(xs):.4f}, "
                f"mean {statistics.fmean(xs):.4f}"
            )
        print(
            "metric cross-check: max relative difference "
            f"{max(r['metric_cross_check_rel'] for r in results):.2e}"
        )
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
