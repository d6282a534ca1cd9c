//! The running energy sums that the MD engines and DSMC read their kinetic stress from in
//! O(1), and the O(N) rescale of the scaled-time cooling state: written once for all three.
//!
//! Each model streams its velocities between events in its own way (MD: free flight under
//! shear, so V_x = C − a v_y τ with C_i = V_x + a v_y τ_i constant in flight; DSMC: the
//! shear and anti-drag applied to velocities stored at a reference time), but each keeps
//! [Σ c², Σ c v_y, Σ v_y², Σ v_z²] of a quantity c that is constant in flight, from which
//! Σ V_x² = Σ c² − 2aτ Σ c v_y + a²τ² Σ v_y² and Σ V_x v_y = Σ c v_y − aτ Σ v_y².

/// [Σ c², Σ c v_y, Σ v_y², Σ v_z²]: c = C_i for MD (see the module doc of `md`), c = V_x at
/// the reference time for DSMC.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnergySums(pub [f64; 4]);

impl EnergySums {
    pub const ZERO: EnergySums = EnergySums([0.0; 4]);

    /// Adds (sign 1) or removes (sign −1) a particle of constant c and velocity v.
    #[inline]
    pub fn add<const D: usize>(&mut self, c: f64, v: &[f64; D], sign: f64) {
        let s = &mut self.0;
        s[0] += sign * c * c;
        s[1] += sign * c * v[1];
        s[2] += sign * v[1] * v[1];
        if D == 3 {
            s[3] += sign * v[2] * v[2];
        }
    }

    /// The sums with a particle whose c is its v_x replaced: velocity `old` by `new`.
    #[inline]
    pub fn replace<const D: usize>(&mut self, old: &[f64; D], new: &[f64; D]) {
        let s = &mut self.0;
        s[0] += new[0] * new[0] - old[0] * old[0];
        s[1] += new[0] * new[1] - old[0] * old[1];
        s[2] += new[1] * new[1] - old[1] * old[1];
        if D == 3 {
            s[3] += new[2] * new[2] - old[2] * old[2];
        }
    }

    /// Kinetic stress over density (xx, yy, zz, xy, xz, yz) of n particles, τ after the
    /// sums' origin, times `growth2` (the square of a common factor of every velocity: the
    /// anti-drag's e^{2bτ} in DSMC, 1 in MD).
    #[inline]
    pub fn stress(&self, a: f64, tau: f64, n: f64, growth2: f64) -> [f64; 6] {
        let [cc, cv, vv, zz] = self.0;
        [
            growth2 * (cc - 2.0 * a * tau * cv + a * a * tau * tau * vv) / n,
            growth2 * vv / n,
            growth2 * zz / n,
            growth2 * (cv - a * tau * vv) / n,
            0.0,
            0.0,
        ]
    }
}

/// Energy per particle from the kinetic stress over density: half its trace.
#[inline]
pub fn energy_of(stress: &[f64; 6]) -> f64 {
    0.5 * (stress[0] + stress[1] + stress[2])
}

/// C = V_x + a v_y τ (constant in free flight) of a particle at (r, v) in the lab frame, τ
/// after the sums' origin.
#[inline]
pub fn flight_constant<const D: usize>(r: &[f64; D], v: &[f64; D], a: f64, tau: f64) -> f64 {
    v[0] - a * r[1] + a * v[1] * tau
}

/// Takes the total momentum out of the velocities and multiplies each by `factor`: the
/// rebase of the scaled-time cooling state (`md::scaled`), where the anti-drag would
/// amplify the momentum's round-off as e^{bt}. `velocity` picks a particle's velocity out
/// of its record.
pub fn remove_drift_and_scale<T, const D: usize>(
    particles: &mut [T],
    velocity: impl Fn(&mut T) -> &mut [f64; D],
    factor: f64,
) {
    let n = particles.len() as f64;
    let mean: [f64; D] =
        std::array::from_fn(|k| particles.iter_mut().map(|p| velocity(p)[k]).sum::<f64>() / n);
    for p in particles.iter_mut() {
        for (v, m) in velocity(p).iter_mut().zip(&mean) {
            *v = (*v - m) * factor;
        }
    }
}

impl crate::state::State for EnergySums {
    fn put(&self, out: &mut Vec<u8>) {
        self.0.put(out);
    }
    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        Ok(EnergySums(crate::state::State::take(input)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The O(1) sums against the stress recomputed from streamed velocities: a sheared gas
    /// of constant C streamed to τ has V_x = C − a v_y τ.
    #[test]
    fn stress_from_the_sums_is_the_streamed_stress() {
        let (a, tau) = (0.3, 1.7);
        let vel = [[0.4, -1.1, 0.2], [-0.9, 0.5, -0.3], [0.1, 0.7, 1.2]];
        let mut sums = EnergySums::ZERO;
        let mut direct = [0.0; 6];
        for v in &vel {
            sums.add::<3>(v[0], v, 1.0);
            let vx = v[0] - a * v[1] * tau;
            direct[0] += vx * vx / 3.0;
            direct[1] += v[1] * v[1] / 3.0;
            direct[2] += v[2] * v[2] / 3.0;
            direct[3] += vx * v[1] / 3.0;
        }
        let p = sums.stress(a, tau, 3.0, 1.0);
        for k in 0..6 {
            assert!((p[k] - direct[k]).abs() < 1e-14, "{p:?} vs {direct:?}");
        }
        let mut moved = sums;
        moved.replace::<3>(&vel[0], &[0.0, 0.0, 0.0]);
        moved.add::<3>(0.0, &[0.0, 0.0, 0.0], 1.0);
        let mut removed = sums;
        removed.add::<3>(vel[0][0], &vel[0], -1.0);
        for k in 0..4 {
            assert!((moved.0[k] - removed.0[k]).abs() < 1e-14);
        }
    }
}
