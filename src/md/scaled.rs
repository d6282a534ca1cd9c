//! The homogeneous cooling state made stationary, exactly: a constant anti-drag dV/dt = bV
//! between collisions (b = ζ(T*)/2 holds the gas at the steady temperature T*, as in DSMC),
//! with no time step.
//!
//! With dV/dt = bV a particle moves as x(t) = x₀ + V₀ (e^{bt} − 1)/b: in the time
//! u = (e^{bt} − 1)/b it flies on a straight line with the constant velocity w = V e^{−bt}.
//! The map t ↦ u is the same for every particle, so collisions happen at the same u, and the
//! collision rule (linear in the velocities) is unchanged: an ordinary cooling MD engine run
//! in u with velocities w *is* the driven gas, seen through
//! t = t_r + ln(1 + b(u − u_r))/b and V = w (1 + b(u − u_r)).
//!
//! The factor f = 1 + b(u − u_r) grows while the w cool; when it reaches 2 (every ln 2 / b of
//! real time, at fixed real times) the engine's velocities are multiplied by 2 and the origin
//! (t_r, u_r) moves to the present, so that w stays of the order of V. The rebase also sets
//! the total momentum to zero: the anti-drag amplifies its round-off as e^{bt}.
//!
//! The energy is never rescaled to its instantaneous value (a thermostat that would set E
//! and remove the very fluctuation measured): E = f² E_w fluctuates freely about its mean.

/// The real time of an engine running in u, and the rebases that keep u small.
#[derive(Clone, Debug)]
pub struct ScaledClock {
    b: f64,
    /// Real time and engine time of the last rebase.
    t_r: f64,
    u_r: f64,
    /// The real time last reached (the engine's u maps onto it up to round-off).
    now: f64,
    rebases: u64,
}

/// Where the engine has to go next on the way to a real time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Leg {
    /// Advance the engine to this u; the real time is then reached.
    Reach(f64),
    /// Advance the engine to this u (where f = 2), then rebase and go on.
    Rebase(f64),
}

impl ScaledClock {
    /// A clock at real time 0 for an engine at time `u`.
    pub fn new(b: f64, u: f64) -> ScaledClock {
        assert!(b > 0.0 && b.is_finite(), "the anti-drag rate must be > 0");
        ScaledClock {
            b,
            t_r: 0.0,
            u_r: u,
            now: 0.0,
            rebases: 0,
        }
    }

    pub fn time(&self) -> f64 {
        self.now
    }

    pub fn rebases(&self) -> u64 {
        self.rebases
    }

    /// V/w = 1 + b(u − u_r) at engine time u.
    pub fn factor(&self, u: f64) -> f64 {
        1.0 + self.b * (u - self.u_r)
    }

    /// The next leg towards real time `t` (≥ the last rebase).
    pub fn leg(&self, t: f64) -> Leg {
        let bt = self.b * (t - self.t_r);
        if bt >= std::f64::consts::LN_2 {
            Leg::Rebase(self.u_r + 1.0 / self.b)
        } else {
            Leg::Reach(self.u_r + bt.exp_m1() / self.b)
        }
    }

    /// The engine, at u with f = 2, has just multiplied its velocities by 2.
    pub fn rebased(&mut self, u: f64) {
        self.t_r += std::f64::consts::LN_2 / self.b;
        self.u_r = u;
        self.rebases += 1;
    }

    /// The real time `t` is reached.
    pub fn reached(&mut self, t: f64) {
        self.now = t;
    }

    /// (b, u_r): what the engine weighs its kicks with (1 + b(u − u_r) = V/w).
    pub fn kick_frame(&self) -> (f64, f64) {
        (self.b, self.u_r)
    }
}

crate::state_struct!(ScaledClock {
    b,
    t_r,
    u_r,
    now,
    rebases
});
#[cfg(test)]
mod tests {
    use super::*;

    /// u(t) = (e^{bt} − 1)/b across rebases: the legs to a real time land on the u that the
    /// unrebased map gives, once the factor 2 per rebase is taken out.
    #[test]
    fn legs_follow_the_exponential_map() {
        let b = 0.3;
        let mut c = ScaledClock::new(b, 5.0);
        let mut u;
        // Real times beyond several rebases; the engine is a clock that just jumps to u.
        for &t in &[0.5, 2.0, 2.31, 7.0, 7.0, 11.9] {
            loop {
                match c.leg(t) {
                    Leg::Reach(target) => {
                        u = target;
                        break;
                    }
                    Leg::Rebase(target) => {
                        u = target;
                        assert!((c.factor(u) - 2.0).abs() < 1e-12);
                        c.rebased(u);
                    }
                }
            }
            c.reached(t);
            // With k rebases, e^{bt} = 2^k (1 + b(u − u_r)).
            let k = c.rebases() as i32;
            let want = (b * t).exp();
            let got = 2f64.powi(k) * c.factor(u);
            assert!((got / want - 1.0).abs() < 1e-12, "t = {t}: {got} vs {want}");
            assert_eq!(k, (b * t / std::f64::consts::LN_2).floor() as i32);
        }
    }
}
