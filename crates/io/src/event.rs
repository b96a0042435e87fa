//! DVS events: a single [`Event`] and the columnar [`EventBatch`] used for throughput.
//!
//! Time is integer microseconds (`i64`), coordinates are top-left based (x = column, y = row), polarity is
//! `true` for ON (brightness increase). See `conventions.md`.

/// One DVS event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Event {
    /// Timestamp in microseconds.
    pub t: i64,
    /// Column, 0 = left.
    pub x: u16,
    /// Row, 0 = top.
    pub y: u16,
    /// ON (`true`) or OFF (`false`).
    pub polarity: bool,
}

impl Event {
    /// Polarity as ±1.
    #[inline]
    pub fn sign(&self) -> i8 {
        if self.polarity {
            1
        } else {
            -1
        }
    }
}

/// Events stored column by column, in non-decreasing time order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EventBatch {
    /// Timestamps, µs.
    pub t: Vec<i64>,
    /// Columns, from the left.
    pub x: Vec<u16>,
    /// Rows, from the top.
    pub y: Vec<u16>,
    /// ON (true) or OFF.
    pub polarity: Vec<bool>,
}

impl EventBatch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty batch with room for `n` events.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            polarity: Vec::with_capacity(n),
        }
    }

    /// Number of events.
    #[inline]
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when the batch holds no event.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Removes every event, keeping the allocation (for batches reused between windows).
    pub fn clear(&mut self) {
        self.t.clear();
        self.x.clear();
        self.y.clear();
        self.polarity.clear();
    }

    /// Appends one event.
    #[inline]
    pub fn push(&mut self, e: Event) {
        self.t.push(e.t);
        self.x.push(e.x);
        self.y.push(e.y);
        self.polarity.push(e.polarity);
    }

    /// The event at index `i`.
    #[inline]
    pub fn get(&self, i: usize) -> Event {
        Event {
            t: self.t[i],
            x: self.x[i],
            y: self.y[i],
            polarity: self.polarity[i],
        }
    }

    /// Iterates over the events as rows.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = Event> + '_ {
        (0..self.len()).map(move |i| self.get(i))
    }

    /// First timestamp, if any.
    pub fn first_t(&self) -> Option<i64> {
        self.t.first().copied()
    }

    /// Last timestamp, if any.
    pub fn last_t(&self) -> Option<i64> {
        self.t.last().copied()
    }

    /// Appends all events of `other`.
    pub fn extend_from(&mut self, other: &EventBatch) {
        self.t.extend_from_slice(&other.t);
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
        self.polarity.extend_from_slice(&other.polarity);
    }

    /// Appends events `range` of `other`.
    pub fn extend_from_range(&mut self, other: &EventBatch, range: std::ops::Range<usize>) {
        self.t.extend_from_slice(&other.t[range.clone()]);
        self.x.extend_from_slice(&other.x[range.clone()]);
        self.y.extend_from_slice(&other.y[range.clone()]);
        self.polarity.extend_from_slice(&other.polarity[range]);
    }

    /// Splits off and returns the events with `t < t_end`; `self` keeps the rest. Requires time order.
    pub fn split_before(&mut self, t_end: i64) -> EventBatch {
        let n = self.t.partition_point(|&t| t < t_end);
        self.split_first(n)
    }

    /// Splits off and returns the first `n` events; `self` keeps the rest.
    pub fn split_first(&mut self, n: usize) -> EventBatch {
        let n = n.min(self.len());
        if n == self.len() {
            return std::mem::take(self);
        }
        let rest_t = self.t.split_off(n);
        let rest_x = self.x.split_off(n);
        let rest_y = self.y.split_off(n);
        let rest_p = self.polarity.split_off(n);
        EventBatch {
            t: std::mem::replace(&mut self.t, rest_t),
            x: std::mem::replace(&mut self.x, rest_x),
            y: std::mem::replace(&mut self.y, rest_y),
            polarity: std::mem::replace(&mut self.polarity, rest_p),
        }
    }

    /// Number of ON events.
    pub fn on_count(&self) -> usize {
        self.polarity.iter().filter(|&&p| p).count()
    }

    /// True when timestamps never decrease.
    pub fn is_time_ordered(&self) -> bool {
        self.t.windows(2).all(|w| w[0] <= w[1])
    }
}

impl FromIterator<Event> for EventBatch {
    fn from_iter<I: IntoIterator<Item = Event>>(iter: I) -> Self {
        let mut b = EventBatch::new();
        for e in iter {
            b.push(e);
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(ts: &[i64]) -> EventBatch {
        ts.iter()
            .map(|&t| Event {
                t,
                x: t as u16,
                y: 1,
                polarity: t % 2 == 0,
            })
            .collect()
    }

    #[test]
    fn split_before_keeps_order_and_data() {
        let mut b = batch(&[1, 2, 3, 5, 8]);
        let head = b.split_before(4);
        assert_eq!(head.t, vec![1, 2, 3]);
        assert_eq!(b.t, vec![5, 8]);
        assert_eq!(b.x, vec![5, 8]);
        let all = b.split_before(100);
        assert_eq!(all.len(), 2);
        assert!(b.is_empty());
    }

    #[test]
    fn on_count_and_order() {
        let b = batch(&[2, 3, 4]);
        assert_eq!(b.on_count(), 2);
        assert!(b.is_time_ordered());
        assert!(!batch(&[3, 2]).is_time_ordered());
    }
}
