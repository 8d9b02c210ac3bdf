//! Static-size aliases used across colro. The target state is
//! `x = [px, py, vx, vy, ax, ay]` (paper II-B).

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// Planar vector (position, velocity, acceleration), metres / seconds.
pub type Vec2 = Vector2<f64>;
/// 2×2 matrix (measurement covariance R).
pub type Mat2 = Matrix2<f64>;
/// Target state `[px, py, vx, vy, ax, ay]`.
pub type State = SVector<f64, 6>;
/// 6×6 state covariance or transition matrix.
pub type Cov = SMatrix<f64, 6, 6>;
/// State dimension.
pub const NX: usize = 6;
