//! The Lees–Edwards boundary of the cell engine, which owns its image offset.
//!
//! The offset Δ(t) = aLt mod L is kept as the strain s(t) = a t − m reduced to [−½, ½) by
//! its integer part m, counted (not recomputed from t: at a t = (m + ½)/a rounding could go
//! either way) at each reset of the strain from ½ to −½, and saved with the engine. The
//! image of (x, y) across y = L is (x − s L, y − L) with v_x − aL: x moves by s L, equal
//! to Δ up to a multiple of L, which keeps ξ = x − s y as it was (the cell engine's cells
//! live in ξ, `md::cells`).

/// The sliding boundary of a box of side `side` sheared at `rate`.
#[derive(Clone, Debug)]
pub struct LeesEdwards {
    rate: f64,
    side: f64,
    /// Integer part of the strain: s(t) = a t − m ∈ [−½, ½).
    m: f64,
}

impl LeesEdwards {
    pub fn new(rate: f64, side: f64) -> LeesEdwards {
        LeesEdwards { rate, side, m: 0.0 }
    }

    /// Box side L.
    #[inline(always)]
    pub fn side(&self) -> f64 {
        self.side
    }

    /// The reduced strain s(t) = a t − m.
    #[inline(always)]
    pub fn strain(&self, t: f64) -> f64 {
        self.rate * t - self.m
    }

    /// Image offset Δ(t) = aLt mod L, from the reduced strain (no large products).
    #[inline]
    pub fn offset(&self, t: f64) -> f64 {
        let s = self.strain(t);
        // s ∈ [−½, ½] but for round-off: comparisons, not f64::floor (a libm call).
        let frac = if (0.0..1.0).contains(&s) {
            s
        } else if (-1.0..0.0).contains(&s) {
            s + 1.0
        } else {
            s - s.floor()
        };
        self.side * frac
    }

    /// The x shift s L and the velocity shift aL of the images across y = L at time t.
    #[inline(always)]
    pub fn image_shift(&self, t: f64) -> (f64, f64) {
        (self.strain(t) * self.side, self.rate * self.side)
    }

    /// Relative position r and velocity g (i minus j) moved to j's image `ky` in y (±1, or
    /// 0: none), at time t.
    #[inline(always)]
    pub fn to_image<const D: usize>(&self, r: &mut [f64; D], g: &mut [f64; D], ky: f64, t: f64) {
        if ky != 0.0 {
            let l = self.side;
            r[1] -= ky * l;
            r[0] -= ky * self.offset(t);
            g[0] -= ky * self.rate * l;
        }
    }

    /// The wrap of a particle at (r, v) across y = L (up) or y = 0 (down) at time t.
    #[inline]
    pub fn wrap_y<const D: usize>(&self, r: &mut [f64; D], v: &mut [f64; D], up: bool, t: f64) {
        let (l, a, s) = (self.side, self.rate, self.strain(t));
        let sign = if up { 1.0 } else { -1.0 };
        r[1] -= sign * l;
        r[0] -= sign * s * l;
        v[0] -= sign * a * l;
    }

    /// When the strain next reaches ½ (at once if it has; never without shear).
    pub fn next_reset(&self, t: f64) -> f64 {
        if self.rate > 0.0 {
            ((self.m + 0.5) / self.rate).max(t)
        } else {
            f64::INFINITY
        }
    }

    /// The strain has reached ½: from now on it counts from −½.
    pub fn reset(&mut self) {
        self.m += 1.0;
    }

    /// The shift of the time origin that keeps Δ = aLt mod L exact: under shear to the last
    /// reset (m/a, after which m is 0), without shear to `now`.
    pub fn take_epoch(&mut self, now: f64) -> f64 {
        if self.rate > 0.0 {
            let shift = self.m / self.rate;
            self.m = 0.0;
            shift
        } else {
            now
        }
    }

    /// The integer part of the strain, as a saved state holds it.
    pub fn turns(&self) -> f64 {
        self.m
    }

    /// The boundary as a saved state left it.
    pub fn restored(rate: f64, side: f64, m: f64) -> LeesEdwards {
        LeesEdwards { rate, side, m }
    }
}

#[cfg(test)]
mod tests {
    use super::LeesEdwards;

    /// The offset from the counted strain against aLt mod L, across many resets, and the
    /// wrap up then down as the identity.
    #[test]
    fn the_counted_offset_is_alt_mod_l() {
        let (a, l) = (0.37, 11.0);
        let mut le = LeesEdwards::new(a, l);
        let mut t = 0.0;
        while t < 40.0 {
            while le.next_reset(t) <= t {
                le.reset();
            }
            let want = (a * l * t).rem_euclid(l);
            let got = le.offset(t);
            let d = (got - want).abs();
            assert!(d.min(l - d) < 1e-11, "t = {t}: {got} vs {want}");
            assert!((-0.5..=0.5).contains(&le.strain(t)), "t = {t}");
            t += 0.173;
        }
        let (mut r, mut v) = ([3.0, 10.5], [0.2, 0.4]);
        le.wrap_y(&mut r, &mut v, true, t);
        le.wrap_y(&mut r, &mut v, false, t);
        assert!((r[0] - 3.0).abs() < 1e-12 && (r[1] - 10.5).abs() < 1e-12);
        assert!((v[0] - 0.2).abs() < 1e-12);
    }
}
