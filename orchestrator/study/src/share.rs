//! `--shard K/N`: one share of a study's jobs.

use anyhow::Result;
use serde::{Deserialize, Serialize};

use colro_data::Usage;

/// `--shard K/N`: the K-th of N shares, K from 1 to N.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub k: u64,
    pub n: u64,
}

impl Shard {
    /// Whether job `i` of the whole study is this share's.
    pub fn has(self, i: u64) -> bool {
        i % self.n == self.k - 1
    }

    /// The indices of this share among `0..jobs`; a usage error if the study
    /// has fewer jobs than shares (a share would run nothing).
    pub fn select(self, jobs: u64) -> Result<Vec<u64>> {
        if self.n > jobs {
            return Err(Usage(format!(
                "--shard {}/{}: the study has {jobs} job(s), fewer than {} shares",
                self.k, self.n, self.n
            ))
            .into());
        }
        Ok((0..jobs).filter(|&i| self.has(i)).collect())
    }
}

/// clap's parser for `K/N`.
pub fn parse_shard(s: &str) -> Result<Shard, String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("`{s}` is not K/N (e.g. 2/3)"))?;
    let num = |x: &str| -> Result<u64, String> {
        x.trim()
            .parse()
            .map_err(|_| format!("`{x}` in `{s}` is not a whole number"))
    };
    let (k, n) = (num(k)?, num(n)?);
    if n == 0 || k == 0 || k > n {
        return Err(format!(
            "share {k} of {n}: K must be from 1 to N and N at least 1"
        ));
    }
    Ok(Shard { k, n })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_are_k_of_n_and_cover_every_job_once() {
        assert_eq!(parse_shard("2/3"), Ok(Shard { k: 2, n: 3 }));
        for bad in ["0/3", "4/3", "x", "1/0", "1/x", "-1/3", "1/3/2"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
        // 7 jobs in 3 shares: 0,3,6 | 1,4 | 2,5.
        let parts: Vec<Vec<u64>> = (1..=3)
            .map(|k| Shard { k, n: 3 }.select(7).unwrap())
            .collect();
        assert_eq!(parts, [vec![0, 3, 6], vec![1, 4], vec![2, 5]]);
        assert!(Shard { k: 1, n: 8 }.select(7).is_err());
    }
}
