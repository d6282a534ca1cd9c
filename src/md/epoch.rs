//! The cell engine's one time rebase.
//!
//! Every time the engine stores counts from an origin `base` that moves forward every few
//! collisions per particle, so that time differences keep full precision in runs of 10⁹
//! collisions and more. A rebase shifts every stored time by the same amount. Each part
//! that stores times implements [`Shift`], and each `shift` (and the engine's own rebase)
//! destructures its struct naming every field: a field added later does not compile until
//! its author has said whether it holds a time.

/// A part whose stored times move when the origin moves forward by `dt`.
pub trait Shift {
    fn shift(&mut self, dt: f64);
}

impl<T: Shift> Shift for [T] {
    fn shift(&mut self, dt: f64) {
        self.iter_mut().for_each(|x| x.shift(dt));
    }
}
