//! The cell grid of the fast engine: cells in the sheared coordinates (ξ, y[, z]), their
//! lists' heads, and the lookup tables a neighbourhood scan reads instead of wrap arithmetic.
//!
//! - [`Grid`]: the cells per side, their widths, the head of each cell's list, and the
//!   neighbour tables (per-axis wraps with their image codes, the fixed offsets of an
//!   interior cell, the joint neighbourhoods of two neighbours).
//! - [`cells_per_side`]: the homogeneous gas' grid (a mean occupancy per cell).
//! - [`refit_grid`]: the grid a clustered gas needs (the occupancy a particle sees held at
//!   the homogeneous design's).
//!
//! The lists' links live in the particles' records (`cells::Body::next`, `cells::Plan::prev`):
//! a scan reads a neighbour's link on the cache line it reads its position from.

/// Mean occupancy the cell size aims at, for d = 2 and 3. Small cells mean cheap
/// neighbourhood scans but many crossings; measured on the `usf bench md` scenes (BENCHMARKS.md):
/// in d = 2 0.8 (cells of 6.3σ in the paper's gas, 8.1 events per collision; 0.6 and 1.0 are
/// 2–4% slower), 0.2–0.3 in d = 3 (cells of ≈ 2σ in the dilute gas, 17 events per collision),
/// and the dense gas is held at cells of σ anyway.
pub const CELL_OCCUPANCY: [f64; 2] = [0.8, 0.2];

/// The grid is refitted (at a re-binning) when the rule's cells per side differ from the
/// present ones by more than this factor: a homogeneous gas, whose measured occupancy only
/// scatters about its target, keeps its grid (and its trajectory) as it always had.
const REFIT_FACTOR: f64 = 1.25;
/// At most this many cells a particle (4 bytes each in `head`), however tight the clusters.
pub const MAX_CELLS_PER_PARTICLE: usize = 16;
/// The end of a cell list, and a particle with no partner.
pub const NONE: u32 = u32::MAX;

/// The cells and their neighbour tables, laid out for `nc` cells per side.
#[derive(Clone, Debug)]
pub struct Grid<const D: usize> {
    /// First particle of each cell's list (`NONE`: empty).
    pub head: Vec<u32>,
    pub nc: [usize; D],
    pub width: [f64; D],
    /// Per axis, for a neighbour coordinate c + o (stored at c + o + 1, o ∈ {−1, 0, 1}):
    /// its wrapped value times the axis' stride in the cell index, and the image it lies in
    /// along that axis (k + 1 for k ∈ {−1, 0, 1}, in bits 2·axis of an image code).
    /// Lookups instead of wrap arithmetic.
    pub axis_cells: [Vec<(u32, u8)>; D],
    /// For a cell away from every boundary: its neighbours' index offsets, all in the home
    /// image; the whole neighbourhood, and per axis the layers at offset −1 and +1.
    pub near_offsets: Vec<i32>,
    pub layer_offsets: [[Vec<i32>; 2]; D],
    /// For two particles in interior cells at neighbour offset number q (in `near_offsets`
    /// order) from each other: which of the first one's neighbour cells the second shares,
    /// and the offsets (from the first one's cell) of the second one's other neighbours
    /// (used in d = 2, see `CellMd::predict_both`).
    pub joint: Vec<Joint>,
}

impl<const D: usize> Grid<D> {
    /// A grid of `nc` cells per side over a box of side `l`, every list empty.
    pub fn new(nc: [usize; D], l: f64) -> Grid<D> {
        Grid {
            head: vec![NONE; nc.iter().product()],
            nc,
            width: std::array::from_fn(|k| l / nc[k] as f64),
            axis_cells: axis_cells(nc),
            near_offsets: neighbour_offsets(nc, None),
            layer_offsets: std::array::from_fn(|k| {
                [
                    neighbour_offsets(nc, Some((k, -1))),
                    neighbour_offsets(nc, Some((k, 1))),
                ]
            }),
            joint: joint_neighbourhoods(nc),
        }
    }

    /// The index of cell `c` in `head`.
    pub fn index(&self, c: &[u32; D]) -> usize {
        c.iter()
            .zip(&self.nc)
            .fold(0usize, |acc, (&ck, &n)| acc * n + ck as usize)
    }

    /// Whether a cell is away from every boundary (its whole neighbourhood in the home image).
    #[inline(always)]
    pub fn interior(&self, c: &[u32; D]) -> bool {
        (0..D).all(|d| c[d].wrapping_sub(1) < self.nc[d] as u32 - 2)
    }
}

/// Cells per side for box side `l` and density `n`; `None` if fewer than 4 fit (the
/// neighbourhood would then wrap onto itself: use the reference engine).
pub fn cells_per_side(d: usize, l: f64, density: f64, sheared: bool) -> Option<[usize; 3]> {
    let occupancy = CELL_OCCUPANCY[if d == 2 { 0 } else { 1 }];
    let target = (occupancy / density).powf(1.0 / d as f64);
    let mut nc = [1usize; 3];
    for (k, slot) in nc.iter_mut().enumerate().take(d) {
        let min = if k == 0 && sheared { 1.125 } else { 1.0 };
        let w = target.max(min);
        // At most 2^10 per side in d = 3 (2^15 in d = 2): indices fit in a u32 with room.
        let n = ((l / w).floor() as usize).min(1 << (30 / d));
        if n < 4 {
            return None;
        }
        *slot = n;
    }
    Some(nc)
}

/// The grid a clustered gas needs: cells shrunk until a particle shares its cell with as
/// many others on average as the design grid offers a homogeneous gas (its occupancy), so
/// that a scan reads about as many particles as there. `seen` is that mean number of others
/// now (Σ n_c² / N − 1, which a homogeneous gas holds at the mean occupancy), `nc` the
/// present cells per side, `design` the homogeneous grid's (`cells_per_side`), `min_width`
/// per axis the contact reach. Cells never grow past the design's; the seen occupancy is
/// taken to scale as the cell volume (clusters larger than cells). `None`: keep `nc`.
pub fn refit_grid<const D: usize>(
    seen: f64,
    nc: [usize; D],
    design: [usize; D],
    l: f64,
    min_width: [f64; D],
    particles: usize,
) -> Option<[usize; D]> {
    let occupancy = CELL_OCCUPANCY[if D == 2 { 0 } else { 1 }];
    if !seen.is_finite() {
        return None;
    }
    // Nobody shares a cell (seen = 0): the design grid, the widest allowed.
    let scale = (seen.max(0.0) / occupancy).powf(1.0 / D as f64);
    let mut want: [usize; D] = std::array::from_fn(|k| {
        let most = ((l / min_width[k]).floor() as usize).min(1 << (30 / D));
        ((nc[k] as f64 * scale).round() as usize).clamp(design[k], most.max(design[k]))
    });
    // The memory bound, applied evenly to every axis.
    let cap = MAX_CELLS_PER_PARTICLE * particles;
    while want.iter().product::<usize>() > cap && want.iter().zip(&design).any(|(w, d)| w > d) {
        for (w, d) in want.iter_mut().zip(&design) {
            *w = ((*w as f64 / 1.05) as usize).max(*d);
        }
    }
    let ratio = want[0] as f64 / nc[0] as f64;
    (!(1.0 / REFIT_FACTOR..=REFIT_FACTOR).contains(&ratio) && want != nc).then_some(want)
}

/// The image code of a cell in the home image along every axis (k + 1 = 1 in each pair of
/// bits): no shift.
pub const fn home_code<const D: usize>() -> u8 {
    if D == 2 { 0b0101 } else { 0b01_0101 }
}

/// The 3^d neighbour steps as vectors, the first axis slowest: the order of every table
/// indexed by neighbour number (`near_offsets`, `Joint::shared`).
fn neighbour_steps<const D: usize>() -> Vec<[i32; D]> {
    (0..3usize.pow(D as u32))
        .map(|k| std::array::from_fn(|d| (k / 3usize.pow((D - 1 - d) as u32) % 3) as i32 - 1))
        .collect()
}

/// A step as a difference of cell indices (valid between cells away from the boundaries).
fn linear_offset<const D: usize>(nc: [usize; D], step: &[i32; D]) -> i32 {
    (0..D)
        .map(|d| step[d] * nc[d + 1..].iter().product::<usize>() as i32)
        .sum()
}

/// Index offsets of the neighbour cells of a cell away from the boundaries: the whole
/// 3^d neighbourhood (`None`) or its layer at offset `side` along `axis`.
fn neighbour_offsets<const D: usize>(nc: [usize; D], layer: Option<(usize, i8)>) -> Vec<i32> {
    neighbour_steps::<D>()
        .iter()
        .filter(|o| layer.is_none_or(|(axis, side)| o[axis] == side as i32))
        .map(|o| linear_offset(nc, o))
        .collect()
}

/// See `Grid::joint`.
#[derive(Clone, Debug)]
pub struct Joint {
    /// Bit p: the p-th neighbour cell of the first particle neighbours the second one too.
    pub shared: u32,
    pub extra: Vec<i32>,
}

/// The `Joint` tables for the 3^d neighbour steps, worked out on the steps as vectors (as
/// index differences, two steps along an axis of 4 cells could alias a step along another).
fn joint_neighbourhoods<const D: usize>(nc: [usize; D]) -> Vec<Joint> {
    let steps = neighbour_steps::<D>();
    let near = |a: &[i32; D], b: &[i32; D]| (0..D).all(|d| (a[d] - b[d]).abs() <= 1);
    steps
        .iter()
        .map(|step| Joint {
            shared: steps
                .iter()
                .enumerate()
                .filter(|(_, o)| near(o, step))
                .fold(0, |m, (p, _)| m | 1 << p),
            extra: steps
                .iter()
                .map(|o| std::array::from_fn(|d| step[d] + o[d]))
                .filter(|o: &[i32; D]| !near(o, &[0; D]))
                .map(|o| linear_offset(nc, &o))
                .collect(),
        })
        .collect()
}

/// The per-axis neighbour lookups of `Grid::axis_cells`.
fn axis_cells<const D: usize>(nc: [usize; D]) -> [Vec<(u32, u8)>; D] {
    let stride = |d: usize| nc[d + 1..].iter().product::<usize>() as u32;
    std::array::from_fn(|d| {
        let n = nc[d] as i64;
        (-1..=n)
            .map(|raw| {
                let (w, k) = if raw >= n {
                    (raw - n, 2u8)
                } else if raw < 0 {
                    (raw + n, 0)
                } else {
                    (raw, 1)
                };
                (w as u32 * stride(d), k << (2 * d))
            })
            .collect()
    })
}

crate::state_struct!(Joint { shared, extra });
crate::state_struct!(Grid<D> {
    head,
    nc,
    width,
    axis_cells,
    near_offsets,
    layer_offsets,
    joint
});
