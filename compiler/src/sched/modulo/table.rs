//! The reservation table: what each row of one fragment's timeline has used of the
//! machine (issue slots, each bank's read and write ports, the two buses). A list
//! schedule has one row per cycle and grows as it goes; a modulo schedule has II rows,
//! cycle `t` using row `t mod II`, so that fragments started every II cycles never
//! compete for a resource.

use crate::scalar::Value;

/// The reservation table: one row per cycle (list) or per cycle mod II (modulo).
pub(super) struct Table {
    ii: Option<u32>,
    pub(super) banks: usize,
    pub(super) slots: Vec<u32>,
    /// Distinct values read from each bank in the row: `reads[row * banks + bank]`.
    reads: Vec<Vec<Value>>,
    pub(super) writes: Vec<Vec<u32>>,
    pub(super) in_bus: Vec<u32>,
    pub(super) out_bus: Vec<u32>,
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
    fn reads_are_kept_per_row_and_bank() {
        let mut t = Table::new(Some(2), 2);
        t.reads_mut(1, 1).push(Value::new(7));
        assert_eq!(t.reads(1, 1), &vec![Value::new(7)]);
        assert!(t.reads(1, 0).is_empty() && t.reads(0, 1).is_empty());
    }
}
