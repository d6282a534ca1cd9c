//! What both MD engines are given: the scene's numbers, shared by the reference engine, the
//! cell-list engine and their common set-up.

/// A scene for molecular dynamics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MdParams {
    pub particles: usize,
    /// Number density n (σ^{-d}).
    pub density: f64,
    pub restitution: f64,
    /// Shear rate a ((T(0)/m)^{1/2}/σ); 0 gives plain periodic boundaries.
    pub shear_rate: f64,
    /// Initial temperature (Maxwellian peculiar velocities, zero momentum, exact T).
    pub temperature: f64,
    /// TC model (Luding & McNamara): a collision of a particle that collided less than
    /// `tc` ago is elastic, which prevents inelastic collapse. 0 turns it off.
    pub tc: f64,
    /// Anti-drag rate b (1/time): dV/dt = bV between collisions, which holds the unsheared
    /// inelastic gas at a steady temperature (the homogeneous cooling state in scaled
    /// variables, `md::scaled`). 0: none (an unsheared inelastic gas then cools by Haff's
    /// law). Needs `shear_rate = 0`.
    pub anti_drag: f64,
}

crate::state_struct!(MdParams {
    particles,
    density,
    restitution,
    shear_rate,
    temperature,
    tc,
    anti_drag
});
