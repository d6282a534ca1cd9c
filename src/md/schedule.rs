//! What the cell engine schedules: each particle's one event, as its plan keeps it, and
//! the events the loop executes.
//!
//! Every particle holds one event in the calendar (`md::calendar`, item i), the earlier of
//! its best collision candidate and its next cell crossing; item N is the re-binning at
//! the strain's reset. A collision is valid if its partner's stamp is still the one it
//! was predicted with; a crossing is always valid (the particle's own events are
//! rescheduled whenever its course changes).

use anyhow::bail;

/// The earliest collision a particle found among its neighbours.
#[derive(Clone, Copy, Debug)]
pub struct Candidate {
    pub time: f64,
    pub j: u32,
    /// j's stamp when the collision was predicted.
    pub sj: u32,
}

pub const NO_CANDIDATE: Candidate = Candidate {
    time: f64::INFINITY,
    j: super::grid::NONE,
    sj: 0,
};

/// A particle's scheduled event, as its plan keeps it (two bytes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Next {
    /// Its collision candidate.
    Pair,
    /// Leaving its cell along `axis`, upwards or not.
    Cross { axis: u8, up: bool },
}

impl Next {
    /// The earlier of a candidate at `pair` and a crossing at `cross`, with its time.
    #[inline(always)]
    pub fn earlier(pair: f64, cross: f64, axis: u8, up: bool) -> (Next, f64) {
        if pair < cross {
            (Next::Pair, pair)
        } else {
            (Next::Cross { axis, up }, cross)
        }
    }
}

/// An event as the loop executes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// Every particle re-binned (the strain reset under shear; the grid refitted).
    Rebin,
    /// i's predicted collision with j, valid if j's stamp is still `sj`.
    Pair { i: usize, j: usize, sj: u32 },
    /// i leaves its cell along `axis`.
    Cross { i: usize, axis: usize, up: bool },
}

/// A saved state keeps a plan's event as one byte, as it always has: u8::MAX for the
/// candidate, 2·axis + up for a crossing.
impl crate::state::State for Next {
    fn put(&self, out: &mut Vec<u8>) {
        let code = match *self {
            Next::Pair => u8::MAX,
            Next::Cross { axis, up } => 2 * axis + up as u8,
        };
        code.put(out);
    }
    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        Ok(match u8::take(input)? {
            u8::MAX => Next::Pair,
            code if code < 6 => Next::Cross {
                axis: code >> 1,
                up: code & 1 != 0,
            },
            code => bail!("a saved MD state schedules event code {code}, which names no event"),
        })
    }
}

crate::state_struct!(Candidate { time, j, sj });

#[cfg(test)]
mod tests {
    use super::Next;
    use crate::state::State;

    /// The enum fits the byte it replaced (the plan stays one cache line), and reads back
    /// every code a saved state may hold.
    #[test]
    fn events_keep_their_saved_byte() {
        assert!(std::mem::size_of::<Next>() <= 2);
        for code in [0u8, 1, 2, 3, 4, 5, u8::MAX] {
            let mut input: &[u8] = &[code];
            let next = Next::take(&mut input).unwrap();
            let mut out = Vec::new();
            next.put(&mut out);
            assert_eq!(out, [code]);
        }
        let mut bad: &[u8] = &[6];
        assert!(Next::take(&mut bad).is_err());
    }
}
