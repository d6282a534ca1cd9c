//! The contact geometry and the collision rule both MD engines share.

/// Time until |r + g τ| = 1 (σ = 1) for an approaching pair, if they meet.
#[inline]
pub fn contact_time<const D: usize>(r: &[f64; D], g: &[f64; D]) -> Option<f64> {
    let b: f64 = (0..D).map(|k| r[k] * g[k]).sum();
    if b >= 0.0 {
        return None;
    }
    let g2 = norm2(g);
    let c = norm2(r) - 1.0;
    let disc = b * b - g2 * c;
    if disc <= 0.0 {
        return None;
    }
    // Stable root; an overlap from round-off (c < 0) collides at once.
    Some((c / (-b + disc.sqrt())).max(0.0))
}

#[inline]
pub fn norm2<const D: usize>(v: &[f64; D]) -> f64 {
    v.iter().map(|c| c * c).sum()
}

/// A smooth inelastic collision at contact: i at r from j, approaching with g = v_i − v_j.
#[derive(Clone, Copy, Debug)]
pub struct Impact<const D: usize> {
    /// Unit normal from j to i.
    pub normal: [f64; D],
    /// v_i −= kick n̂, v_j += kick n̂, with kick = ½(1 + α) g·n̂.
    pub kick: f64,
    /// Kinetic energy lost, ¼(1 − α²)(g·n̂)².
    pub dissipated: f64,
    /// |r|, σ = 1 but for round-off.
    pub distance: f64,
}

impl<const D: usize> Impact<D> {
    /// The kick on both velocities: v_i −= kick n̂, v_j += kick n̂.
    #[inline(always)]
    pub fn apply(&self, vi: &mut [f64; D], vj: &mut [f64; D]) {
        for (k, nk) in self.normal.iter().enumerate() {
            vi[k] -= self.kick * nk;
            vj[k] += self.kick * nk;
        }
    }
}

#[inline]
pub fn impact<const D: usize>(r: &[f64; D], g: &[f64; D], alpha: f64) -> Impact<D> {
    let distance = norm2(r).sqrt();
    let normal: [f64; D] = std::array::from_fn(|k| r[k] / distance);
    let gn: f64 = (0..D).map(|k| g[k] * normal[k]).sum();
    Impact {
        normal,
        kick: 0.5 * (1.0 + alpha) * gn,
        dissipated: 0.25 * (1.0 - alpha * alpha) * gn * gn,
        distance,
    }
}

/// The collision rule both engines apply: restitution α, but with the TC model (t_c > 0)
/// a collision within t_c of either particle's previous one is elastic. Keeps each
/// particle's last collision time and counts the collisions it made elastic; with t_c = 0
/// every collision has the restitution α.
#[derive(Clone, Debug)]
pub struct CollisionRule {
    alpha: f64,
    tc: f64,
    last: Vec<f64>,
    elastic: u64,
}

impl CollisionRule {
    pub fn new(alpha: f64, tc: f64, particles: usize) -> CollisionRule {
        CollisionRule {
            alpha,
            tc,
            last: vec![f64::NEG_INFINITY; particles],
            elastic: 0,
        }
    }

    /// The restitution of the collision of i and j at time t, which it records.
    #[inline]
    pub fn collide(&mut self, i: usize, j: usize, t: f64) -> f64 {
        let recent = self.tc > 0.0 && (t - self.last[i] < self.tc || t - self.last[j] < self.tc);
        self.elastic += recent as u64;
        self.last[i] = t;
        self.last[j] = t;
        if recent { 1.0 } else { self.alpha }
    }

    /// The impact of i, at r from j and approaching with g = v_i − v_j, at time t.
    #[inline]
    pub fn impact<const D: usize>(
        &mut self,
        i: usize,
        j: usize,
        t: f64,
        r: &[f64; D],
        g: &[f64; D],
    ) -> Impact<D> {
        let alpha = self.collide(i, j, t);
        impact(r, g, alpha)
    }

    /// Collisions made elastic so far.
    pub fn elastic(&self) -> u64 {
        self.elastic
    }
}

impl super::epoch::Shift for CollisionRule {
    fn shift(&mut self, dt: f64) {
        let CollisionRule {
            alpha: _,
            tc: _,
            last,
            elastic: _,
        } = self;
        last.iter_mut().for_each(|c| *c -= dt);
    }
}

crate::state_struct!(CollisionRule {
    alpha,
    tc,
    last,
    elastic
});
