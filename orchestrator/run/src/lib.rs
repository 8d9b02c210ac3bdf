//! Launching and supervising runs: `colro run` (`run`), its processes and
//! their supervision (`supervise`), runs over several hosts (`hosts`) and
//! their parts gathered (`gather`), and runs in process (`batch`).

pub mod batch;
pub mod gather;
pub mod hosts;
pub mod run;
pub mod supervise;
