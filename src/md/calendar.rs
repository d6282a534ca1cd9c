//! The event queue of the cell engine: a calendar (bucket) queue with one entry per item.
//!
//! Event-driven MD reschedules the event it just processed, and the new time usually lies
//! far behind the front: in a heap that entry sinks through every level (≈ 360 instructions
//! per update with 2000 particles, a fifth of all the engine's work). Here time is cut into
//! buckets of a width tuned to hold about one event each; an update unlinks the item from
//! its bucket and links it into another (O(1)), and the earliest event is found by scanning
//! the current bucket only (G. Paul, J. Comput. Phys. 221, 615 (2007), in a simpler form:
//! no sorted front bucket). Items beyond the calendar's horizon wait in an overflow list
//! that is redistributed once per turn of the calendar; items at infinity are set aside.
//!
//! The order is exact and deterministic: the earliest time first, ties by the smaller item.

const NONE: u32 = u32::MAX;
/// Bucket tags beyond the calendar: the overflow list, and items never due.
const OVERFLOW: u32 = u32::MAX - 1;
const NEVER: u32 = u32::MAX;

/// Bucket numbers are capped here (2^62).
const FAR: f64 = 4.611_686_018_427_388e18;

/// Buckets after the current one that `upcoming` looks into.
const LOOKAHEAD: i64 = 2;

/// Events per bucket the width aims at near the front of the queue.
const PER_BUCKET: f64 = 1.0;

#[derive(Clone, Debug)]
pub struct Calendar {
    items: Vec<Item>,
    /// First item of each bucket slot; `heads.len()` is a power of 2.
    heads: Vec<u32>,
    overflow: u32,
    /// Absolute number of the current bucket: bucket k covers [origin + kΔ, origin + (k+1)Δ).
    current: i64,
    origin: f64,
    inv_width: f64,
    /// Items linked into the bucket slots (not the overflow or the never set).
    in_buckets: usize,
}

/// One item's key and its place in a bucket's doubly linked list, together: an update
/// touches one record.
#[derive(Clone, Copy, Debug)]
struct Item {
    time: f64,
    next: u32,
    prev: u32,
    /// The bucket slot, or OVERFLOW / NEVER.
    bucket: u32,
}

#[inline(always)]
fn before(a: (f64, u32), b: (f64, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

impl Calendar {
    /// `n` items, all at infinity.
    pub fn new(n: usize) -> Calendar {
        let slots = (4 * n).next_power_of_two().max(16);
        Calendar {
            items: vec![
                Item {
                    time: f64::INFINITY,
                    next: NONE,
                    prev: NONE,
                    bucket: NEVER,
                };
                n
            ],
            heads: vec![NONE; slots],
            overflow: NONE,
            current: 0,
            origin: 0.0,
            inv_width: 1.0,
            in_buckets: 0,
        }
    }

    #[cfg(test)]
    fn time_of(&self, item: usize) -> f64 {
        self.items[item].time
    }

    /// Absolute bucket number of a finite time, never before the current bucket.
    #[inline(always)]
    fn number(&self, time: f64) -> i64 {
        // The cast truncates, a floor for the non-negative (and f64::floor is a libm call);
        // a time before the calendar's start is clamped to the current bucket anyway, and
        // one absurdly far ahead is capped at 2^62, still past any horizon, so that moving
        // the calendar forward can never overflow.
        let x = (time - self.origin) * self.inv_width;
        if x <= 0.0 {
            self.current
        } else {
            (x.min(FAR) as i64).max(self.current)
        }
    }

    #[inline(always)]
    fn unlink(&mut self, item: usize) {
        let b = self.items[item].bucket;
        if b == NEVER {
            return;
        }
        let (p, n) = (self.items[item].prev, self.items[item].next);
        if p != NONE {
            self.items[p as usize].next = n;
        } else if b == OVERFLOW {
            self.overflow = n;
        } else {
            self.heads[b as usize] = n;
        }
        if n != NONE {
            self.items[n as usize].prev = p;
        }
        if b != OVERFLOW {
            self.in_buckets -= 1;
        }
    }

    #[inline(always)]
    fn link(&mut self, item: usize) {
        let time = self.items[item].time;
        if time == f64::INFINITY {
            self.items[item].bucket = NEVER;
            return;
        }
        let k = self.number(time);
        let mask = self.heads.len() as i64 - 1;
        let head = if k - self.current > mask {
            self.items[item].bucket = OVERFLOW;
            &mut self.overflow
        } else {
            let slot = (k & mask) as usize;
            self.items[item].bucket = slot as u32;
            self.in_buckets += 1;
            &mut self.heads[slot]
        };
        let h = *head;
        *head = item as u32;
        self.items[item].next = h;
        self.items[item].prev = NONE;
        if h != NONE {
            self.items[h as usize].prev = item as u32;
        }
    }

    /// Gives `item` the time `time` (infinity: never due).
    #[inline]
    pub fn set(&mut self, item: usize, time: f64) {
        self.unlink(item);
        self.items[item].time = time;
        self.link(item);
    }

    /// The earliest item and its time, (_, infinity) if none is due. Moves the calendar
    /// forward past empty buckets, which is why it needs `&mut`; call it only when every
    /// item that will be set later is due no earlier than the item it returns.
    pub fn top(&mut self) -> (usize, f64) {
        if self.in_buckets == 0 && !self.jump_to_overflow() {
            return (0, f64::INFINITY);
        }
        let mask = self.heads.len() as i64 - 1;
        // Some bucket within one turn is not empty (a wrap's redistribution only adds).
        loop {
            let mut j = self.heads[(self.current & mask) as usize];
            if j != NONE {
                let items = &self.items;
                let mut best = (items[j as usize].time, j);
                j = items[j as usize].next;
                while j != NONE {
                    let it = &items[j as usize];
                    if before((it.time, j), best) {
                        best = (it.time, j);
                    }
                    j = it.next;
                }
                return (best.1 as usize, best.0);
            }
            self.current += 1;
            if self.current & mask == 0 {
                self.redistribute();
            }
        }
    }

    /// Items due soon after the earliest: the first of each of the next few non-empty
    /// buckets (the order within a bucket is not looked at). What is worth fetching from
    /// memory early; some will have been set again before their turn.
    #[inline(always)]
    pub fn upcoming(&self) -> impl Iterator<Item = usize> + '_ {
        let mask = self.heads.len() as i64 - 1;
        (1..=LOOKAHEAD)
            .map(move |k| self.heads[((self.current + k) & mask) as usize])
            .filter(|&h| h != NONE)
            .map(|h| h as usize)
    }

    /// With nothing within the horizon, moves the calendar to the earliest overflow item's
    /// bucket; false if there is none.
    #[cold]
    fn jump_to_overflow(&mut self) -> bool {
        if self.overflow == NONE {
            return false;
        }
        let mut k = i64::MAX;
        let mut j = self.overflow;
        while j != NONE {
            k = k.min(self.number(self.items[j as usize].time));
            j = self.items[j as usize].next;
        }
        self.current = k;
        self.redistribute();
        true
    }

    /// Moves the overflow items that the horizon now reaches into their buckets.
    fn redistribute(&mut self) {
        let mut j = self.overflow;
        self.overflow = NONE;
        while j != NONE {
            let item = j as usize;
            j = self.items[item].next;
            self.items[item].bucket = NEVER;
            self.link(item);
        }
    }

    /// Re-tunes the bucket width to the present spread of the events, with the calendar's
    /// start at `now`, and files every item afresh (O(n)). Keys are kept as they are.
    pub fn rebuild(&mut self, now: f64) {
        // Mean lead of the events over `now`: with n events of that mean lead due, about
        // n / lead of them fall per unit time at the front.
        let (sum, count) = self
            .items
            .iter()
            .filter(|it| it.time.is_finite())
            .fold((0.0, 0usize), |(s, c), it| {
                (s + (it.time - now).max(0.0), c + 1)
            });
        let lead = sum / count as f64;
        let width = PER_BUCKET * lead / count as f64;
        self.inv_width = if width.is_finite() && width > 0.0 {
            1.0 / width
        } else {
            1.0
        };
        self.origin = now;
        self.current = 0;
        self.heads.iter_mut().for_each(|h| *h = NONE);
        self.overflow = NONE;
        self.in_buckets = 0;
        for item in 0..self.items.len() {
            self.items[item].bucket = NEVER;
            self.link(item);
        }
    }

    /// Subtracts `dt` from every key, then rebuilds: the order is unchanged.
    pub fn shift(&mut self, dt: f64, now: f64) {
        self.items.iter_mut().for_each(|it| it.time -= dt);
        self.rebuild(now);
    }
}

crate::state_struct!(Item {
    time,
    next,
    prev,
    bucket
});
crate::state_struct!(Calendar {
    items,
    heads,
    overflow,
    current,
    origin,
    inv_width,
    in_buckets
});
#[cfg(test)]
mod tests {
    use super::*;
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
