//! The contact geometry both MD engines share.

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
