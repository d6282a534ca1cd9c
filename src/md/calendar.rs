//! The event queue of the cell engine: one key per item, the earliest first.
//!
//! Event-driven MD reschedules the event it just processed, and the new time usually lies
//! far behind the front: in a heap that entry sinks through every level (≈ 360 instructions
//! per update with 2000 particles). A calendar cuts time into bins (G. Paul, J. Comput.
//! Phys. 221, 615 (2007)); here a bin holds about `PER_BIN` events, and only the bin at the
//! front is ordered, sorted when it becomes the front.
//!
//! An update appends an entry (time, item) to the end of its bin and leaves the item's
//! earlier entry where it is: the item's key (`due`) is the truth, and an entry whose time
//! is no longer its item's key is stale, dropped when it is met. In a big box this is what
//! matters: unlinking from doubly linked bucket lists touched four random places of a large
//! array at every update (the item, both its list neighbours, the bucket's head), where an
//! append touches the end of one bin, and the bins near the front, where most updates
//! land, stay in cache. The ordered front also tells the next events exactly, which the
//! engine fetches from memory ahead of their turn (`upcoming`).
//! Items beyond the calendar's horizon wait in an overflow list that is refiled once per
//! turn of the calendar; items at infinity have no entry.
//!
//! The order is exact and deterministic: the earliest time first, ties by the smaller item,
//! whatever the bin width (which only sets the cost).

use crate::state::State;

/// Bin numbers are capped here (2^62).
const FAR: f64 = 4.611_686_018_427_388e18;

/// Events per bin the width aims at: the length of the front.
const PER_BIN: f64 = 64.0;

/// Bins the calendar's ring covers, per `PER_BIN` items: the horizon, about four mean leads.
const TURN: usize = 4;

/// Slices of a bin in the counting sort that orders the front.
const SUB: usize = 64;

#[derive(Clone, Copy, Debug)]
struct Entry {
    time: f64,
    item: u32,
}

const NO_ENTRY: Entry = Entry { time: 0.0, item: 0 };
const NONE: u32 = u32::MAX;

/// Entries a chunk of a bin holds: with its link and length, 248 bytes.
const CHUNK: usize = 15;

/// Bins are lists of chunks from one pool, so that a bin's room is returned when it is
/// poured into the front: every bin passes the front, where it holds PER_BIN entries, and
/// room kept per bin would add up to TURN entries a particle (64 B) where the bins hold
/// about one. The free chunks are reused last-freed first, while still in cache.
#[derive(Clone, Debug)]
struct Chunk {
    entries: [Entry; CHUNK],
    len: u32,
    next: u32,
}

/// A bin: its first and last chunk (NONE: empty).
#[derive(Clone, Copy, Debug)]
struct Bin {
    head: u32,
    tail: u32,
}

const EMPTY: Bin = Bin {
    head: NONE,
    tail: NONE,
};

/// The order of entries as integers: the time's bits (a non-negative float's bits order as
/// the float; −0 is taken as +0, as `<` sees them), then the item. Integer comparisons make
/// sorting a front bin cheap.
#[inline(always)]
fn order(e: &Entry) -> (u64, u32) {
    let bits = (e.time + 0.0).to_bits();
    // Negative times (none in the engine, whose times count from the present) order too.
    let key = if bits >> 63 == 0 {
        bits | 1 << 63
    } else {
        !bits
    };
    (key, e.item)
}

/// Whether an entry still holds its item's key (a later set leaves it stale).
#[inline(always)]
fn live(due: &[f64], e: &Entry) -> bool {
    due[e.item as usize] == e.time
}

#[derive(Clone, Debug)]
pub struct Calendar {
    /// Each item's key (infinity: never due).
    due: Vec<f64>,
    /// The entries of the bins up to `current`, the front, sorted (the earliest last) once
    /// `sorted`: before the first `rebuild` every item falls into the front (the width is
    /// not known yet), and is pushed unsorted, since sorted insertion would take O(n²).
    front: Vec<Entry>,
    sorted: bool,
    /// The ring of bins after `current`; `bins.len()` is a power of 2.
    bins: Vec<Bin>,
    pool: Vec<Chunk>,
    /// First free chunk of the pool, linked through `next`.
    free: u32,
    /// A bin's entries on their way to the front (kept for its allocation).
    pouring: Vec<Entry>,
    /// Entries in `bins`, stale ones included.
    in_bins: usize,
    overflow: Vec<Entry>,
    /// Absolute number of the front bin: bin k covers [origin + kΔ, origin + (k+1)Δ).
    current: i64,
    origin: f64,
    inv_width: f64,
}

impl Calendar {
    /// `n` items, all at infinity.
    pub fn new(n: usize) -> Calendar {
        let slots = (TURN * n)
            .div_ceil(PER_BIN as usize)
            .next_power_of_two()
            .max(16);
        Calendar {
            due: vec![f64::INFINITY; n],
            front: Vec::new(),
            sorted: false,
            bins: vec![EMPTY; slots],
            pool: Vec::new(),
            free: NONE,
            pouring: Vec::new(),
            in_bins: 0,
            overflow: Vec::new(),
            current: 0,
            origin: 0.0,
            // No width before the first `rebuild`: every item goes to the front.
            inv_width: 0.0,
        }
    }

    #[cfg(test)]
    fn time_of(&self, item: usize) -> f64 {
        self.due[item]
    }

    /// Absolute bin number of a finite time, never before the current bin.
    #[inline(always)]
    fn number(&self, time: f64) -> i64 {
        // The cast truncates, a floor for the non-negative (and f64::floor is a libm call);
        // a time before the calendar's start is clamped to the current bin anyway, and one
        // absurdly far ahead is capped at 2^62, still past any horizon, so that moving the
        // calendar forward can never overflow.
        let x = (time - self.origin) * self.inv_width;
        if x <= 0.0 {
            self.current
        } else {
            (x.min(FAR) as i64).max(self.current)
        }
    }

    #[inline(always)]
    fn file(&mut self, e: Entry) {
        let k = self.number(e.time) - self.current;
        let mask = self.bins.len() as i64 - 1;
        if k == 0 {
            if self.sorted {
                // Rare (a bin is a small slice of the events' leads), and the front short.
                let at = self.front.partition_point(|x| order(x) > order(&e));
                self.front.insert(at, e);
            } else {
                self.front.push(e);
            }
        } else if k > mask {
            self.overflow.push(e);
        } else {
            let slot = ((self.current + k) & mask) as usize;
            self.append(slot, e);
            self.in_bins += 1;
        }
    }

    #[inline(always)]
    fn append(&mut self, slot: usize, e: Entry) {
        let bin = self.bins[slot];
        if bin.tail == NONE || self.pool[bin.tail as usize].len as usize == CHUNK {
            let c = if self.free != NONE {
                let c = self.free;
                self.free = self.pool[c as usize].next;
                c
            } else {
                self.pool.push(Chunk {
                    entries: [NO_ENTRY; CHUNK],
                    len: 0,
                    next: NONE,
                });
                (self.pool.len() - 1) as u32
            };
            let chunk = &mut self.pool[c as usize];
            chunk.len = 0;
            chunk.next = NONE;
            if bin.tail == NONE {
                self.bins[slot].head = c;
            } else {
                self.pool[bin.tail as usize].next = c;
            }
            self.bins[slot].tail = c;
        }
        let chunk = &mut self.pool[self.bins[slot].tail as usize];
        chunk.entries[chunk.len as usize] = e;
        chunk.len += 1;
    }

    /// Takes a bin's entries out into `pouring` and returns its chunks to the pool.
    fn empty_bin(&mut self, slot: usize) {
        let mut c = self.bins[slot].head;
        self.bins[slot] = EMPTY;
        while c != NONE {
            let chunk = &self.pool[c as usize];
            let next = chunk.next;
            self.pouring
                .extend_from_slice(&chunk.entries[..chunk.len as usize]);
            self.pool[c as usize].next = self.free;
            self.free = c;
            c = next;
        }
    }

    #[inline(always)]
    fn valid(&self, e: &Entry) -> bool {
        live(&self.due, e)
    }

    /// Files `item` at its key, if it is ever due.
    #[inline(always)]
    fn file_due(&mut self, item: usize) {
        let time = self.due[item];
        if time != f64::INFINITY {
            self.file(Entry {
                time,
                item: item as u32,
            });
        }
    }

    /// Gives `item` the time `time` (infinity: never due).
    #[inline]
    pub fn set(&mut self, item: usize, time: f64) {
        debug_assert!(!time.is_nan(), "item {item} set to NaN");
        self.due[item] = time;
        self.file_due(item);
    }

    /// The earliest item and its time, (_, infinity) if none is due. Moves the calendar
    /// forward past the front bin when it is spent, which is why it needs `&mut`; call it
    /// only when every item that will be set later is due no earlier than the item it
    /// returns.
    pub fn top(&mut self) -> (usize, f64) {
        if !self.sorted {
            self.front
                .sort_unstable_by_key(|e| std::cmp::Reverse(order(e)));
            self.sorted = true;
        }
        loop {
            while let Some(e) = self.front.last() {
                if self.valid(e) {
                    return (e.item as usize, e.time);
                }
                self.front.pop();
            }
            if self.in_bins == 0 && !self.jump_to_overflow() {
                return (0, f64::INFINITY);
            }
            self.advance();
        }
    }

    /// The items due after the earliest, as the front stands (some stale, or set again
    /// before their turn): what is worth fetching from memory early.
    #[inline(always)]
    pub fn upcoming(&self) -> impl Iterator<Item = usize> + '_ {
        self.front
            .iter()
            .rev()
            .skip(1)
            .take(2)
            .map(|e| e.item as usize)
    }

    /// Moves the front to the next bin and sorts its live entries into the front.
    fn advance(&mut self) {
        let mask = self.bins.len() as i64 - 1;
        self.current += 1;
        if self.current & mask == 0 {
            self.redistribute();
        }
        let slot = (self.current & mask) as usize;
        self.pouring.clear();
        self.empty_bin(slot);
        self.in_bins -= self.pouring.len();
        let mut bin = std::mem::take(&mut self.pouring);
        let due = &self.due;
        bin.retain(|e| live(due, e));
        // With the overflow's entries of this bin, just refiled.
        bin.append(&mut self.front);
        self.sort_into_front(&bin);
        self.pouring = bin;
    }

    /// Makes the front the entries of the current bin, latest first: a counting sort on
    /// `SUB` slices of the bin (a position monotone in time, so slices come in time order),
    /// then an insertion sort for the order within slices (about one entry each).
    fn sort_into_front(&mut self, bin: &[Entry]) {
        let (origin, inv_width, base) = (self.origin, self.inv_width, self.current as f64);
        let slice = |e: &Entry| {
            let x = ((e.time - origin) * inv_width - base) * SUB as f64;
            x.clamp(0.0, (SUB - 1) as f64) as usize
        };
        let mut start = [0u32; SUB];
        for e in bin {
            start[slice(e)] += 1;
        }
        let mut at = 0;
        for s in start.iter_mut().rev() {
            let n = *s;
            *s = at;
            at += n;
        }
        self.front.clear();
        self.front.resize(bin.len(), Entry { time: 0.0, item: 0 });
        for e in bin {
            let s = &mut start[slice(e)];
            self.front[*s as usize] = *e;
            *s += 1;
        }
        let front = &mut self.front[..];
        for i in 1..front.len() {
            let e = front[i];
            let key = order(&e);
            let mut j = i;
            while j > 0 && order(&front[j - 1]) < key {
                front[j] = front[j - 1];
                j -= 1;
            }
            front[j] = e;
        }
    }

    /// With nothing within the horizon, moves the calendar to just before the earliest live
    /// overflow entry's bin; false if there is none.
    #[cold]
    fn jump_to_overflow(&mut self) -> bool {
        let due = &self.due;
        self.overflow.retain(|e| live(due, e));
        let Some(k) = self.overflow.iter().map(|e| self.number(e.time)).min() else {
            return false;
        };
        // `advance` then steps onto bin k and refiles the overflow when the ring turns.
        self.current = k - 1;
        self.redistribute();
        true
    }

    /// Moves the overflow entries that the horizon now reaches into their bins.
    fn redistribute(&mut self) {
        let waiting = std::mem::take(&mut self.overflow);
        for e in waiting {
            if self.valid(&e) {
                self.file(e);
            }
        }
    }

    /// Re-tunes the bin width to the present spread of the events, with the calendar's
    /// start at `now`, and files every item afresh (O(n)), stale entries dropped. Keys are
    /// kept as they are.
    pub fn rebuild(&mut self, now: f64) {
        // Mean lead of the events over `now`: with n events of that mean lead due, about
        // n / lead of them fall per unit time at the front.
        let (sum, count) = self
            .due
            .iter()
            .filter(|t| t.is_finite())
            .fold((0.0, 0usize), |(s, c), &t| (s + (t - now).max(0.0), c + 1));
        let lead = sum / count as f64;
        let width = PER_BIN * lead / count as f64;
        self.inv_width = if width.is_finite() && width > 0.0 {
            1.0 / width
        } else {
            1.0
        };
        self.origin = now;
        self.current = 0;
        // Only the first rebuild finds a long front (everything set before it).
        self.front.clear();
        self.front.shrink_to(4 * PER_BIN as usize);
        self.sorted = true;
        self.bins.iter_mut().for_each(|b| *b = EMPTY);
        self.pool.clear();
        self.free = NONE;
        self.in_bins = 0;
        self.overflow.clear();
        (0..self.due.len()).for_each(|item| self.file_due(item));
    }

    /// Subtracts `dt` from every key, then rebuilds: the order is unchanged.
    pub fn shift(&mut self, dt: f64, now: f64) {
        self.due.iter_mut().for_each(|t| *t -= dt);
        self.rebuild(now);
    }
}

/// Saved as the keys and the width: the entries are refiled on restore, which gives the
/// same order (the order is the keys'), with the stale entries dropped.
impl State for Calendar {
    fn put(&self, out: &mut Vec<u8>) {
        self.due.put(out);
        self.origin.put(out);
        self.inv_width.put(out);
        self.current.put(out);
    }
    fn take(input: &mut &[u8]) -> anyhow::Result<Self> {
        let due = Vec::<f64>::take(input)?;
        let (origin, inv_width, current) =
            (f64::take(input)?, f64::take(input)?, i64::take(input)?);
        let mut q = Calendar::new(due.len());
        q.due = due;
        q.origin = origin;
        q.inv_width = inv_width;
        q.current = current;
        (0..q.due.len()).for_each(|item| q.file_due(item));
        Ok(q)
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    fn before(a: (f64, u32), b: (f64, u32)) -> bool {
        a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
    }
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    /// The calendar against a brute-force minimum, under the access pattern of the engine:
    /// the earliest item is taken and given a later time (sometimes infinity, sometimes a
    /// far one past the horizon), other items are moved too, and the keys are shifted and
    /// re-tuned now and then.
    #[test]
    fn calendar_pops_in_exact_order() {
        let mut rng = Pcg64Mcg::seed_from_u64(7);
        let n = 300;
        let mut q = Calendar::new(n);
        let mut keys = vec![f64::INFINITY; n];
        for (i, k) in keys.iter_mut().enumerate() {
            *k = rng.random::<f64>();
            q.set(i, *k);
        }
        q.rebuild(0.0);
        let mut now = 0.0;
        for step in 0..200_000 {
            let (i, t) = q.top();
            let want =
                (0..n)
                    .map(|j| (keys[j], j as u32))
                    .fold(
                        (f64::INFINITY, u32::MAX),
                        |b, e| if before(e, b) { e } else { b },
                    );
            assert_eq!((i, t), (want.1 as usize, want.0), "step {step}");
            assert!(t >= now);
            now = t;
            let lead = match rng.random_range(0..20) {
                0 => f64::INFINITY,
                1 => 1e3 * rng.random::<f64>(),
                2 => 0.0,
                _ => rng.random::<f64>(),
            };
            keys[i] = now + lead;
            q.set(i, keys[i]);
            if rng.random_range(0..4) == 0 {
                let j = rng.random_range(0..n);
                keys[j] = now + rng.random::<f64>();
                q.set(j, keys[j]);
            }
            if step % 50_000 == 49_999 {
                let dt = now;
                keys.iter_mut().for_each(|k| *k -= dt);
                q.shift(dt, 0.0);
                // Subtraction is monotone: the order survives, ties at most are created.
                now = 0.0;
            }
        }
    }

    /// Times so far ahead that their bucket numbers would overflow are still ordered.
    #[test]
    fn absurdly_far_times_keep_their_order() {
        let mut q = Calendar::new(4);
        q.set(0, 1.0);
        q.set(1, 2.0);
        q.rebuild(0.0);
        q.set(2, 1e300);
        q.set(3, 1e301);
        let mut order = Vec::new();
        for _ in 0..4 {
            let (i, t) = q.top();
            order.push(i);
            q.set(i, f64::INFINITY);
            assert!(t.is_finite());
        }
        assert_eq!(order, [0, 1, 2, 3]);
        assert_eq!(q.top().1, f64::INFINITY);
        // And a near event set after the calendar jumped far ahead still comes first.
        q.set(0, 1e300);
        q.set(1, 1e299);
        assert_eq!(q.top(), (1, 1e299));
    }

    /// A calendar saved in the middle of a run (stale entries in its bins, an overflow,
    /// a front half spent) and restored gives the same items in the same order.
    #[test]
    fn a_restored_calendar_pops_the_same_sequence() {
        let mut rng = Pcg64Mcg::seed_from_u64(11);
        let n = 500;
        let mut q = Calendar::new(n);
        for i in 0..n {
            q.set(i, rng.random::<f64>());
        }
        q.rebuild(0.0);
        let drive = |q: &mut Calendar, rng: &mut Pcg64Mcg, steps: usize| {
            let mut seen = Vec::new();
            for _ in 0..steps {
                let (i, t) = q.top();
                seen.push((i, t.to_bits()));
                let lead = if rng.random_range(0..50) == 0 {
                    1e4
                } else {
                    rng.random::<f64>()
                };
                q.set(i, t + lead);
                let j = rng.random_range(0..n);
                q.set(j, t + rng.random::<f64>());
            }
            seen
        };
        drive(&mut q, &mut rng, 20_000);
        let mut copy: Calendar = crate::state::restore(&crate::state::save(&q)).unwrap();
        let mut rng_copy = rng.clone();
        assert_eq!(
            drive(&mut q, &mut rng, 20_000),
            drive(&mut copy, &mut rng_copy, 20_000)
        );
    }

    #[test]
    fn empty_and_all_infinite_calendars_have_nothing_due() {
        let mut q = Calendar::new(5);
        assert_eq!(q.top().1, f64::INFINITY);
        q.rebuild(0.0);
        assert_eq!(q.top().1, f64::INFINITY);
        q.set(3, 2.5);
        assert_eq!(q.top(), (3, 2.5));
        assert_eq!(q.time_of(3), 2.5);
    }
}
