//! The reorder window: events held in time order until they are older than
//! the window's front by the lag, in a ring buffer of fixed capacity.
//!
//! Ordering: by [`Event::order_key`] (time, then sensor, then antenna pair);
//! events with equal keys keep their order of arrival. The buffer is
//! allocated once, when the engine is built; its capacity is
//! [`capacity_for_lag`]. When it is full, the engine fuses the oldest held
//! event before its lag has passed to make room (see
//! [`crate::fusion::Engine::push`]): nothing is dropped, and an event that
//! arrives later but sorts before that one is counted late.

use alloc::vec;
use alloc::vec::Vec;

#[cfg(test)]
use crate::event::Sensor;
use crate::event::{Event, Measurement};

/// The window's front is the median time of this many latest arrivals.
const RECENT_TIMES: usize = 15;

/// Capacity of the reorder buffer for a lag of `lag` s: room for 2000
/// events per second of lag (a 1 kHz IMU and every other sensor together
/// stay well below), plus 64, at most about a million.
pub fn capacity_for_lag(lag: f64) -> usize {
    64 + (lag * 2000.0).min(1.0e6) as usize
}

/// A fixed-capacity ring of events sorted by [`Event::order_key`].
#[derive(Clone, Debug)]
pub struct ReorderBuffer {
    slots: Vec<Event>,
    head: usize,
    len: usize,
}

impl ReorderBuffer {
    /// An empty buffer holding at most `capacity` (≥ 1) events.
    pub fn with_capacity(capacity: usize) -> Self {
        let empty = Event::new(0.0, Measurement::Baro { altitude: 0.0 });
        Self {
            slots: vec![empty; capacity.max(1)],
            head: 0,
            len: 0,
        }
    }

    /// Events held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when no event is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True when another event does not fit.
    pub fn is_full(&self) -> bool {
        self.len == self.slots.len()
    }

    /// The storage index of the k-th held event (`k` ≤ capacity).
    fn slot(&self, k: usize) -> usize {
        let i = self.head + k;
        if i >= self.slots.len() {
            i - self.slots.len()
        } else {
            i
        }
    }

    /// The oldest event held.
    pub fn front(&self) -> Option<&Event> {
        (self.len > 0).then(|| &self.slots[self.head])
    }

    /// Takes the oldest event held.
    pub fn pop_front(&mut self) -> Option<Event> {
        if self.len == 0 {
            return None;
        }
        let event = self.slots[self.head];
        self.head = self.slot(1);
        self.len -= 1;
        Some(event)
    }

    /// Inserts `event` after every held event whose key is not greater
    /// (so equal keys keep their order of arrival); when the buffer is
    /// full, gives the event back.
    pub fn insert(&mut self, event: Event) -> Result<(), Event> {
        if self.is_full() {
            return Err(event);
        }
        let key = event.order_key();
        // Events mostly arrive in order: search from the back.
        let mut position = self.len;
        while position > 0 && self.slots[self.slot(position - 1)].order_key() > key {
            position -= 1;
        }
        for k in (position..self.len).rev() {
            let (from, to) = (self.slot(k), self.slot(k + 1));
            self.slots[to] = self.slots[from];
        }
        let at = self.slot(position);
        self.slots[at] = event;
        self.len += 1;
        Ok(())
    }
}

/// The reorder window: the buffer, its front and the time fused so far.
#[derive(Clone, Debug)]
pub(crate) struct ReorderWindow {
    /// The held events.
    pub buffer: ReorderBuffer,
    /// The latest arrivals' times, a ring in arrival order.
    recent_times: [f64; RECENT_TIMES],
    /// The same times in ascending order (the first `recent_count`), kept
    /// sorted one arrival at a time so the median is read, not selected.
    recent_sorted: [f64; RECENT_TIMES],
    recent_next: usize,
    recent_count: usize,
    /// The window's front, s: the latest median of [`RECENT_TIMES`] arrivals.
    front: f64,
    /// Time of the last event taken out to be fused, s: anything older is late.
    pub fused_until: f64,
}

impl ReorderWindow {
    /// An empty window for a lag of `lag` s.
    pub fn new(lag: f64) -> Self {
        Self {
            buffer: ReorderBuffer::with_capacity(capacity_for_lag(lag)),
            recent_times: [0.0; RECENT_TIMES],
            recent_sorted: [0.0; RECENT_TIMES],
            recent_next: 0,
            recent_count: 0,
            front: f64::NEG_INFINITY,
            fused_until: f64::NEG_INFINITY,
        }
    }

    /// Records an arrival at `t`. The window's front is the median of the
    /// latest arrivals' times, so a timestamp far ahead of the rest (a
    /// clock glitch) cannot make every later event late: it waits in the
    /// buffer for its time. Until that many have arrived the front does
    /// not move (events wait).
    pub fn arrived(&mut self, t: f64) {
        // The oldest time leaves the sorted copy (mostly its first entry);
        // the new one is sorted in from the end (mostly its last).
        let sorted = &mut self.recent_sorted;
        if self.recent_count == RECENT_TIMES {
            let oldest = self.recent_times[self.recent_next].to_bits();
            let at = sorted
                .iter()
                .position(|v| v.to_bits() == oldest)
                .expect("the oldest time is held");
            sorted.copy_within(at + 1.., at);
            self.recent_count -= 1;
        }
        let mut at = self.recent_count;
        while at > 0 && sorted[at - 1].total_cmp(&t).is_gt() {
            sorted[at] = sorted[at - 1];
            at -= 1;
        }
        sorted[at] = t;
        self.recent_count += 1;
        self.recent_times[self.recent_next] = t;
        self.recent_next = (self.recent_next + 1) % RECENT_TIMES;
        if self.recent_count == RECENT_TIMES {
            self.front = self.front.max(sorted[RECENT_TIMES / 2]);
        }
    }

    /// Takes the oldest held event if it has left the window of `lag` s.
    pub fn pop_released(&mut self, lag: f64) -> Option<Event> {
        let release_before = self.front - lag;
        if self.buffer.front()?.t > release_before {
            return None;
        }
        self.buffer.pop_front()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn baro(t: f64, altitude: f64) -> Event {
        Event::new(t, Measurement::Baro { altitude })
    }

    #[test]
    fn ring_keeps_key_order_and_arrival_order_of_equal_keys() {
        let mut ring = ReorderBuffer::with_capacity(8);
        // Wrap the ring around first.
        for k in 0..5 {
            ring.insert(baro(f64::from(k), 0.0)).unwrap();
        }
        for _ in 0..5 {
            ring.pop_front().unwrap();
        }
        let times = [3.0, 1.0, 2.0, 1.0, 5.0, 0.5, 2.0, 1.0];
        for (k, &t) in times.iter().enumerate() {
            ring.insert(baro(t, k as f64)).unwrap();
        }
        assert!(ring.is_full());
        let mut reference: Vec<(f64, f64)> = times
            .iter()
            .enumerate()
            .map(|(k, &t)| (t, k as f64))
            .collect();
        reference.sort_by(|a, b| a.0.total_cmp(&b.0)); // stable
        for (t, k) in reference {
            let e = ring.pop_front().unwrap();
            let Measurement::Baro { altitude } = e.measurement else {
                panic!("not the baro event")
            };
            assert_eq!((e.t, altitude), (t, k));
        }
        assert!(ring.is_empty());
    }

    #[test]
    fn a_full_ring_gives_the_event_back() {
        let mut ring = ReorderBuffer::with_capacity(2);
        ring.insert(baro(1.0, 0.0)).unwrap();
        ring.insert(baro(2.0, 0.0)).unwrap();
        assert_eq!(ring.insert(baro(0.5, 7.0)).unwrap_err().t, 0.5);
        assert_eq!(ring.len(), 2);
        assert_eq!(ring.front().unwrap().t, 1.0);
    }

    #[test]
    fn a_full_window_fuses_its_oldest_event_early_and_loses_none() {
        let mut config = crate::config::Config::with_antennas(
            vec![[0.0, 0.0, 0.0]],
            vec![[2.0, 0.0, 0.0], [0.0, 2.0, 0.0]],
        );
        config.filter.lag = 0.05;
        let capacity = capacity_for_lag(config.filter.lag);
        assert_eq!(capacity, 164);
        let mut engine = crate::fusion::Engine::new(config).unwrap();
        let skipped = |e: &crate::fusion::Engine| e.counters().get(Sensor::Baro).skipped;
        // Barometer readings before the start (each is skipped when it is
        // taken out of the window), all inside the lag of the newest: the
        // window holds them until it is full.
        let dt = 1.0e-5;
        let n = capacity + 40;
        for k in 0..capacity {
            engine.push(baro(k as f64 * dt, 0.0));
        }
        assert_eq!(skipped(&engine), 0, "nothing has left the lag window");
        for k in capacity..n {
            engine.push(baro(k as f64 * dt, 0.0));
        }
        // Each arrival beyond the capacity took the oldest out first.
        assert_eq!(skipped(&engine), 40);
        // An event older than the last one taken out is late (and makes no
        // room); one inside the window takes the oldest out and is sorted in.
        engine.push(baro(38.5 * dt, 0.0));
        assert_eq!(engine.counters().get(Sensor::Baro).late, 1);
        assert_eq!(skipped(&engine), 40);
        engine.push(baro(100.5 * dt, 0.0));
        assert_eq!(engine.counters().get(Sensor::Baro).late, 1);
        assert_eq!(skipped(&engine), 41);
        engine.flush();
        let counters = engine.counters().get(Sensor::Baro);
        assert_eq!(
            counters.skipped + counters.late,
            n as u64 + 2,
            "every event counted once"
        );
    }

    #[test]
    fn the_front_is_the_running_median_of_the_latest_arrivals() {
        // Out-of-order times with repeats and a glitch far ahead: after
        // every arrival the front is the largest median so far of the
        // latest RECENT_TIMES times, selected afresh here.
        let mut window = ReorderWindow::new(0.1);
        let mut state = 5u64;
        let mut times = Vec::new();
        let mut expected = f64::NEG_INFINITY;
        for k in 0..400 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let jitter = ((state >> 40) % 7) as f64 * 0.01;
            let t = if k == 200 {
                1.0e6
            } else {
                k as f64 * 0.01 - jitter
            };
            window.arrived(t);
            times.push(t);
            if times.len() >= RECENT_TIMES {
                let mut recent = times[times.len() - RECENT_TIMES..].to_vec();
                recent.sort_by(|a, b| a.total_cmp(b));
                expected = expected.max(recent[RECENT_TIMES / 2]);
            }
            assert_eq!(window.front.to_bits(), expected.to_bits(), "arrival {k}");
        }
    }
}
