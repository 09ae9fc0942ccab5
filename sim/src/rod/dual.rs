//! Forward-mode dual numbers with six derivative directions.
//!
//! The shooting Jacobian is the derivative of the tip residual with respect to the six unknown
//! base-wrench components. Integrating the rod ODE once in `Dual6` carries all six variational
//! equations along with the state, so the Jacobian is exact for the discretised problem (the
//! derivative of the very RK4 map that produced the residual), and Newton converges
//! quadratically. The ODE uses only `+ − ×`, so nothing else is needed.

use std::ops::{Add, Mul, Neg, Sub};

/// Numbers the rod ODE can be evaluated in: `f64` for plain solves, [`Dual6`] for Jacobians.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    /// A constant (zero derivative).
    fn constant(x: f64) -> Self;
    /// The value part.
    fn value(self) -> f64;
    /// Multiplication by a constant, cheaper than by a `constant`.
    fn scale(self, c: f64) -> Self;
}

impl Real for f64 {
    #[inline]
    fn constant(x: f64) -> Self {
        x
    }
    #[inline]
    fn value(self) -> f64 {
        self
    }
    #[inline]
    fn scale(self, c: f64) -> Self {
        self * c
    }
}

/// A value and its derivatives along six directions.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Dual6 {
    /// The value.
    pub v: f64,
    /// The six directional derivatives.
    pub d: [f64; 6],
}

impl Dual6 {
    /// The `k`-th unknown with value `v`: derivative 1 along direction `k`.
    pub fn variable(v: f64, k: usize) -> Self {
        let mut d = [0.0; 6];
        d[k] = 1.0;
        Self { v, d }
    }
}

impl Add for Dual6 {
    type Output = Self;
    #[inline]
    fn add(self, o: Self) -> Self {
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(o.d) {
            *a += b;
        }
        Self { v: self.v + o.v, d }
    }
}

impl Sub for Dual6 {
    type Output = Self;
    #[inline]
    fn sub(self, o: Self) -> Self {
        let mut d = self.d;
        for (a, b) in d.iter_mut().zip(o.d) {
            *a -= b;
        }
        Self { v: self.v - o.v, d }
    }
}

impl Mul for Dual6 {
    type Output = Self;
    #[inline]
    fn mul(self, o: Self) -> Self {
        let mut d = [0.0; 6];
        for k in 0..6 {
            d[k] = self.d[k] * o.v + self.v * o.d[k];
        }
        Self { v: self.v * o.v, d }
    }
}

impl Neg for Dual6 {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        let mut d = self.d;
        for a in d.iter_mut() {
            *a = -*a;
        }
        Self { v: -self.v, d }
    }
}

impl Real for Dual6 {
    #[inline]
    fn constant(x: f64) -> Self {
        Self { v: x, d: [0.0; 6] }
    }
    #[inline]
    fn value(self) -> f64 {
        self.v
    }
    #[inline]
    fn scale(self, c: f64) -> Self {
        let mut d = self.d;
        for a in d.iter_mut() {
            *a *= c;
        }
        Self { v: self.v * c, d }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_follow_the_product_rule() {
        let x = Dual6::variable(3.0, 0);
        let y = Dual6::variable(-2.0, 1);
        // f = x² y − 4x + y, ∂f/∂x = 2xy − 4 = −16, ∂f/∂y = x² + 1 = 10.
        let f = x * x * y - x.scale(4.0) + y;
        assert_eq!(f.v, -18.0 - 12.0 - 2.0);
        assert_eq!(f.d[0], -16.0);
        assert_eq!(f.d[1], 10.0);
        assert_eq!(f.d[2..], [0.0; 4]);
        assert_eq!((-f).d[0], 16.0);
    }
}
