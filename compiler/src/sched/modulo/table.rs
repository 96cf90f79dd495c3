//! The reservation table: what each row of one fragment's timeline has used of the
//! machine (issue slots, each bank's read and write ports, the two buses). A list
//! schedule has one row per cycle and grows as it goes; a modulo schedule has II rows,
//! cycle `t` using row `t mod II`, so that fragments started every II cycles never
//! compete for a resource.
//!
//! The buses are shared by the processing elements (SPEC section 3): PE `p` runs local
//! cycle `t` at global cycle `t + p`, so one PE's transfer at local cycle `t` is, over
//! the PEs, a transfer in each of the global cycles `t, t + 1, ..., t + PEs - 1`. The
//! bus rows count those: a transfer at `t` adds one to rows `t .. t + PEs - 1` (mod II,
//! a row more than once when PEs > II), and it fits when no row it adds to then exceeds
//! the bus width. With width 1 a PE's transfers are at least PEs cycles apart,
//! circularly mod II; no row belongs to one PE and II need not be a multiple of PEs.

use crate::scalar::Value;

/// Which bus a transfer uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Bus {
    Input,
    Output,
}

/// The reservation table: one row per cycle (list) or per cycle mod II (modulo).
pub(super) struct Table {
    ii: Option<u32>,
    pub(super) banks: usize,
    pub(super) slots: Vec<u32>,
    /// Distinct values read from each bank in the row: `reads[row * banks + bank]`.
    reads: Vec<Vec<Value>>,
    pub(super) writes: Vec<Vec<u32>>,
    /// Transfers occupying each row of the buses, all PEs together (module doc).
    in_bus: Vec<u32>,
    out_bus: Vec<u32>,
}

impl Table {
    pub(super) fn new(ii: Option<u32>, banks: usize) -> Table {
        let mut t = Table {
            ii,
            banks,
            slots: Vec::new(),
            reads: Vec::new(),
            writes: Vec::new(),
            in_bus: Vec::new(),
            out_bus: Vec::new(),
        };
        if let Some(ii) = ii {
            t.grow(ii as usize);
        }
        t
    }

    fn grow(&mut self, rows: usize) {
        while self.slots.len() < rows {
            self.slots.push(0);
            self.reads.extend((0..self.banks).map(|_| Vec::new()));
            self.writes.push(vec![0; self.banks]);
            self.in_bus.push(0);
            self.out_bus.push(0);
        }
    }

    /// The rows a transfer at `cycle` occupies, each with how many times (`pes` in
    /// all: once each, or, in a modulo table with PEs > II, whole turns and a part). A
    /// list table must have grown to `cycle + pes` rows.
    fn bus_rows(&self, cycle: u32, pes: u32) -> impl Iterator<Item = (usize, u32)> {
        let (span, ii) = match self.ii {
            Some(ii) => (pes.min(ii), ii),
            None => (pes, u32::MAX),
        };
        // Offset k < II recurs at k, k + II, ...: ceil((pes - k) / II) times.
        (0..span).map(move |k| (((cycle + k) % ii) as usize, (pes - k).div_ceil(ii)))
    }

    /// Can one more transfer start at `cycle` on `bus`, `width` transfers a cycle wide?
    /// See the module doc.
    pub(super) fn bus_fits(&mut self, bus: Bus, cycle: u32, pes: u32, width: u32) -> bool {
        if self.ii.is_none() {
            self.grow((cycle + pes) as usize);
        }
        let counts = self.bus(bus);
        self.bus_rows(cycle, pes)
            .all(|(r, hits)| counts[r] + hits <= width)
    }

    /// Take the bus rows of a transfer at `cycle` (after [`Table::bus_fits`]).
    pub(super) fn take_bus(&mut self, bus: Bus, cycle: u32, pes: u32) {
        if self.ii.is_none() {
            self.grow((cycle + pes) as usize);
        }
        for (r, hits) in self.bus_rows(cycle, pes).collect::<Vec<_>>() {
            self.bus_mut(bus)[r] += hits;
        }
    }

    /// How many more transfers the bus would still hold after one at `cycle` (which
    /// must fit): exact for a bus 1 wide in a modulo table, where each run of `L` free
    /// rows around the circle holds `floor(L / PEs)`; unlimited for a list table or a
    /// wider bus (whose packings the placer does not count).
    pub(super) fn room(&self, bus: Bus, cycle: u32, pes: u32, width: u32) -> u32 {
        let Some(ii) = self.ii.filter(|_| width == 1 && pes > 0) else {
            return u32::MAX;
        };
        if pes > ii {
            return 0;
        }
        let counts = self.bus(bus);
        let busy = |r: u32| {
            let off = (r + ii - cycle % ii) % ii;
            off < pes || counts[r as usize] > 0
        };
        // Walk the circle from the end of the new transfer, which is busy.
        let start = (cycle + pes - 1) % ii;
        let (mut run, mut room) = (0u32, 0u32);
        for k in 1..=ii {
            let r = (start + k) % ii;
            if busy(r) {
                room += run / pes;
                run = 0;
            } else {
                run += 1;
            }
        }
        room + run / pes
    }

    fn bus(&self, bus: Bus) -> &[u32] {
        match bus {
            Bus::Input => &self.in_bus,
            Bus::Output => &self.out_bus,
        }
    }

    fn bus_mut(&mut self, bus: Bus) -> &mut Vec<u32> {
        match bus {
            Bus::Input => &mut self.in_bus,
            Bus::Output => &mut self.out_bus,
        }
    }

    pub(super) fn row(&mut self, cycle: u32) -> usize {
        let r = match self.ii {
            Some(ii) => (cycle % ii) as usize,
            None => cycle as usize,
        };
        self.grow(r + 1);
        r
    }

    /// The distinct values read from bank `b` in `row`.
    pub(super) fn reads(&self, row: usize, b: usize) -> &Vec<Value> {
        &self.reads[row * self.banks + b]
    }

    pub(super) fn reads_mut(&mut self, row: usize, b: usize) -> &mut Vec<Value> {
        &mut self.reads[row * self.banks + b]
    }

    /// Rows in use (list mode): beyond them the table is empty.
    pub(super) fn used_rows(&self) -> u32 {
        self.slots.len() as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::entity::EntityRef;

    #[test]
    fn modulo_rows_wrap_at_ii() {
        let mut t = Table::new(Some(4), 2);
        assert_eq!(t.used_rows(), 4);
        assert_eq!([1, 4, 6, 11].map(|c| t.row(c)), [1, 0, 2, 3]);
        // Wrapping never grows a modulo table.
        assert_eq!(t.used_rows(), 4);
    }

    #[test]
    fn list_rows_grow_to_the_cycle_used() {
        let mut t = Table::new(None, 3);
        assert_eq!(t.used_rows(), 0);
        assert_eq!(t.row(5), 5);
        assert_eq!(t.used_rows(), 6);
        assert_eq!(
            (t.slots.len(), t.writes[5].len(), t.in_bus.len()),
            (6, 3, 6)
        );
    }

    #[test]
    fn a_transfer_occupies_one_row_per_pe_around_the_circle() {
        // II 6, 4 PEs, width 1: a transfer at 4 takes rows 4, 5, 0, 1.
        let mut t = Table::new(Some(6), 1);
        assert!(t.bus_fits(Bus::Input, 4, 4, 1));
        t.take_bus(Bus::Input, 4, 4);
        assert_eq!(t.in_bus, [1, 1, 0, 0, 1, 1]);
        // Nothing else fits at width 1: every start within 3 rows of 4, circularly, clashes,
        // and 6 rows hold one 4-row transfer.
        assert!((0..6).all(|c| !t.bus_fits(Bus::Input, c, 4, 1)));
        // At width 2, a second and a third fit where they pack (0 and 2 wrap together).
        assert!(t.bus_fits(Bus::Input, 0, 4, 2));
        t.take_bus(Bus::Input, 0, 4);
        assert!(t.bus_fits(Bus::Input, 2, 4, 2));
        t.take_bus(Bus::Input, 2, 4);
        assert_eq!(t.in_bus, [2, 2, 2, 2, 2, 2]);
        // The output bus is apart.
        assert!(t.bus_fits(Bus::Output, 3, 4, 1));
    }

    #[test]
    fn ii_below_the_pes_takes_rows_more_than_once() {
        // II 3, 4 PEs: rows 1, 2, 0, 1: row 1 twice.
        let mut t = Table::new(Some(3), 1);
        assert!(!t.bus_fits(Bus::Input, 1, 4, 1));
        assert!(t.bus_fits(Bus::Input, 1, 4, 2));
        t.take_bus(Bus::Input, 1, 4);
        assert_eq!(t.in_bus, [1, 2, 1]);
        assert!(!t.bus_fits(Bus::Input, 0, 4, 2));
        assert!(t.bus_fits(Bus::Input, 0, 4, 3));
    }

    #[test]
    fn room_counts_whole_transfers_in_the_free_runs() {
        // II 12, 4 PEs: a transfer at 0 leaves 4..11, room for two; one at 3 leaves 7..11
        // and 0..2, a run of 8 around the wrap, room for two.
        let mut t = Table::new(Some(12), 1);
        assert_eq!(t.room(Bus::Output, 0, 4, 1), 2);
        assert_eq!(t.room(Bus::Output, 3, 4, 1), 2);
        t.take_bus(Bus::Output, 0, 4);
        // Now 4..11 is free: at 4 or 8 one more fits, at 5 none (4 and 9..11 are short).
        assert_eq!(t.room(Bus::Output, 4, 4, 1), 1);
        assert_eq!(t.room(Bus::Output, 5, 4, 1), 0);
        assert_eq!(t.room(Bus::Output, 8, 4, 1), 1);
        // Wider buses and list tables are not counted.
        assert_eq!(t.room(Bus::Output, 5, 4, 2), u32::MAX);
        assert_eq!(Table::new(None, 1).room(Bus::Output, 5, 4, 1), u32::MAX);
    }

    #[test]
    fn list_tables_grow_to_the_last_pes_row() {
        let mut t = Table::new(None, 1);
        t.take_bus(Bus::Input, 2, 4);
        assert_eq!(t.in_bus, [0, 0, 1, 1, 1, 1]);
        assert!(!t.bus_fits(Bus::Input, 5, 4, 1));
        assert!(t.bus_fits(Bus::Input, 6, 4, 1));
    }

    #[test]
    fn reads_are_kept_per_row_and_bank() {
        let mut t = Table::new(Some(2), 2);
        t.reads_mut(1, 1).push(Value::new(7));
        assert_eq!(t.reads(1, 1), &vec![Value::new(7)]);
        assert!(t.reads(1, 0).is_empty() && t.reads(0, 1).is_empty());
    }
}
