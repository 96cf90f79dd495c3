//! Bank choice: which register bank each value goes to. Never a bank where a reader's
//! other operands already use up the read ports ([`Placer::excluded_banks`]); among the
//! rest, one with a free register, then the fewest live values, then the lowest number
//! ([`Placer::bank_preference`]). The constants and params are coloured before
//! anything is placed ([`Placer::place_preloads`]); an input's components, which land
//! in one cycle through a write port each, are chosen together
//! ([`Placer::greedy_banks`], then [`Placer::search_banks`]).

use super::{preload_values, Attempt, Placer, PreloadBanks, StageKey};
use crate::entity::EntityRef;
use crate::scalar::{Operand, Value};
use crate::sched::is_preload;

/// Bank `b` as a bit of a bank set (a validated machine has at most 64 banks).
pub(super) fn bank_bit(b: u8) -> u64 {
    1u64.checked_shl(u32::from(b)).unwrap_or(0)
}

/// Bank choices tried for one input's components in one row before giving up on it.
const SEARCH_STEPS: u32 = 512;

impl Placer<'_> {
    /// True when bank `b` would make some reader of `v` read more distinct values from
    /// `b` than it has ports.
    pub(super) fn excluded(&self, v: Value, b: u8) -> bool {
        self.excluded_banks(v) & bank_bit(b) != 0
    }

    /// [`Placer::excluded`] for every bank at once, as bits (at most 64 banks).
    ///
    /// Kept up to date by [`Placer::put_bank`] rather than scanned: a value read by
    /// hundreds of ops (a constant, an input of a long stage) is asked about for each op
    /// that reads it, and a scan of all its readers per question (memoised, but the memo
    /// was forgotten whenever a value read with it took a bank) made the placement
    /// quadratic in the stage's length.
    pub(super) fn excluded_banks(&self, vk: Value) -> u64 {
        if self.machine.read_ports == 0 {
            return if self.readers[vk].is_empty() { 0 } else { !0 };
        }
        self.excluded[vk]
    }

    /// Set a value's bank (`None`: none yet). For each reader of `k`, the banks excluded
    /// by that reader for the other values of its operand list may change: their
    /// counts ([`Placer::excluded_count`]) follow.
    pub(super) fn put_bank(&mut self, k: Value, b: Option<u8>) {
        let old = self.bank[k];
        if old == b {
            return;
        }
        let (readers, lists) = (self.readers, self.list_ids);
        if self.machine.read_ports == 1 {
            // One port: a reader excludes for `x` the banks of its other operands, so only
            // `k`'s old and new banks can change, and only where no third operand holds
            // them.
            for &r in &readers[k] {
                let list = &lists[r as usize];
                for &x in list.iter().filter(|&&x| x != k) {
                    let rest = list
                        .iter()
                        .filter(|&&q| q != x && q != k)
                        .filter_map(|&q| self.bank[q])
                        .fold(0, |m, b| m | bank_bit(b));
                    let before = rest | old.map_or(0, bank_bit);
                    let after = rest | b.map_or(0, bank_bit);
                    if before != after {
                        self.shift_excluded(x, before, after);
                    }
                }
            }
            self.bank[k] = b;
            return;
        }
        for &r in &readers[k] {
            let list = &lists[r as usize];
            for &x in list.iter().filter(|&&x| x != k) {
                let before = self.co_read_mask(list, x, (k, old));
                let after = self.co_read_mask(list, x, (k, b));
                if before != after {
                    self.shift_excluded(x, before, after);
                }
            }
        }
        self.bank[k] = b;
    }

    /// The banks in which the values of one reader's operand `list` other than `vk`
    /// already use up the read ports, with value `k` taken to be in bank `bk`.
    fn co_read_mask(&self, list: &[Value], vk: Value, (k, bk): (Value, Option<u8>)) -> u64 {
        let ports = self.machine.read_ports;
        let bank = |q: Value| if q == k { bk } else { self.bank[q] };
        let others = list.iter().filter(|&&o| o != vk);
        if ports == 1 {
            // Any other operand's bank (the usual machine: the short way).
            return others
                .filter_map(|&o| bank(o))
                .fold(0, |m, b| m | bank_bit(b));
        }
        let mut mask = 0u64;
        for &o in list.iter().filter(|&&o| o != vk) {
            let Some(b) = bank(o) else {
                continue;
            };
            if mask & bank_bit(b) != 0 {
                continue;
            }
            let others = list
                .iter()
                .filter(|&&q| q != vk && bank(q) == Some(b))
                .count();
            if others as u32 >= ports {
                mask |= bank_bit(b);
            }
        }
        mask
    }

    /// One reader's excluded banks for `x` went from `before` to `after`.
    fn shift_excluded(&mut self, x: Value, before: u64, after: u64) {
        let banks = self.table.banks;
        let base = x.index() * banks;
        let mut gone = before & !after;
        while gone != 0 {
            let b = gone.trailing_zeros() as usize;
            gone &= gone - 1;
            let c = &mut self.excluded_count[base + b];
            *c -= 1;
            if *c == 0 {
                self.excluded[x] &= !(1u64 << b);
            }
        }
        let mut new = after & !before;
        while new != 0 {
            let b = new.trailing_zeros() as usize;
            new &= new - 1;
            let c = &mut self.excluded_count[base + b];
            *c += 1;
            self.excluded[x] |= 1u64 << b;
        }
    }

    /// The excluded banks of every value counted afresh from the banks (after the banks
    /// were set without [`Placer::put_bank`]).
    fn recount_excluded(&mut self) {
        self.excluded_count.fill(0);
        self.excluded.values_mut().for_each(|m| *m = 0);
        let lists = self.list_ids;
        for list in lists {
            for &x in list {
                let none = (x, self.bank[x]);
                let mask = self.co_read_mask(list, x, none);
                self.shift_excluded(x, 0, mask);
            }
        }
    }

    /// [`Placer::excluded_banks`] by a scan of all readers (what the counts must agree
    /// with).
    #[cfg(test)]
    fn scan_excluded(&self, vk: Value) -> u64 {
        let readers = &self.readers[vk];
        if self.machine.read_ports == 0 {
            return if readers.is_empty() { 0 } else { !0 };
        }
        let lists = self.list_ids;
        readers.iter().fold(0, |m, &r| {
            m | self.co_read_mask(&lists[r as usize], vk, (vk, self.bank[vk]))
        })
    }

    pub(super) fn bank_of(&self, o: Operand) -> Option<u8> {
        self.bank[self.ids.of(o)]
    }

    pub(super) fn set_bank(&mut self, o: Operand, b: Option<u8>) {
        let k = self.ids.of(o);
        self.put_bank(k, b);
    }

    /// A bank for `v` landing in table row `wrow`, next to `extra` writes landing with it.
    /// `Ok(None)`: no write port free in that row; `Err`: no bank can ever work.
    pub(super) fn pick_bank(
        &self,
        v: Operand,
        wrow: Option<usize>,
        extra: &[u8],
    ) -> Attempt<Option<u8>> {
        let mut best: Option<((bool, u32, u64), u8)> = None;
        let mut any_allowed = false;
        let excluded = self.excluded_banks(self.ids.of(v));
        for b in 0..self.machine.register_banks as u8 {
            if excluded & bank_bit(b) != 0 {
                continue;
            }
            any_allowed = true;
            if let Some(r) = wrow {
                let w = self.table.writes[r][b as usize]
                    + extra.iter().filter(|&&e| e == b).count() as u32;
                if w >= self.machine.write_ports {
                    continue;
                }
            }
            let key = self.bank_preference(b);
            if best.is_none_or(|k| key < k.0) {
                best = Some((key, b));
            }
        }
        if !any_allowed {
            return Err(format!(
                "the operands read together with {v} cannot be spread over {} banks",
                self.machine.register_banks
            ));
        }
        Ok(best.map(|k| k.1))
    }

    /// How banks rank for a new value, least first: one with a free register, then the
    /// fewest live values, then the lowest number.
    pub(super) fn bank_preference(&self, b: u8) -> (bool, u32, u64) {
        let load = self.load[b as usize];
        let tie = match self.opts.variant {
            0 => u64::from(b),
            v => super::mix(u64::from(b), v),
        };
        (load >= self.machine.registers_per_bank, load, tie)
    }

    /// Can `v` move to bank `to` without breaking a committed read, its landing write or
    /// the co-read rule?
    pub(super) fn can_move(&self, k: Value, to: u8) -> bool {
        let ti = to as usize;
        if self.bank[k] == Some(to)
            || self.excluded(k, to)
            || self.load[ti] >= self.machine.registers_per_bank
        {
            return false;
        }
        if let Some(r) = self.write_row[k] {
            if self.table.writes[r][ti] >= self.machine.write_ports {
                return false;
            }
        }
        self.read_rows[k]
            .iter()
            .all(|&r| (self.table.reads(r, ti).len() as u32) < self.machine.read_ports)
    }

    pub(super) fn move_value(&mut self, k: Value, to: u8) {
        let Some(from) = self.bank[k] else {
            return;
        };
        let (fi, ti) = (from as usize, to as usize);
        if let Some(r) = self.write_row[k] {
            self.table.writes[r][fi] -= 1;
            self.table.writes[r][ti] += 1;
        }
        for &r in &self.read_rows[k] {
            self.table.reads_mut(r, fi).retain(|&o| o != k);
            self.table.reads_mut(r, ti).push(k);
        }
        if self.is_live(k) {
            self.load[fi] -= 1;
            self.load[ti] += 1;
        }
        self.put_bank(k, Some(to));
    }

    /// Banks for the constants and params, chosen before anything is placed: a greedy
    /// colouring of the values read together (the constants, params and input
    /// components), busiest first, so that a value read with many others (a constant
    /// shared by every component, an input read by a whole chain) gets a bank first and
    /// the rest avoid it. Input components only guide the choice here; they take their
    /// banks when they land.
    pub(super) fn place_preloads(&mut self, masks: &[u8]) {
        let mut vals: Vec<Operand> = preload_values(self.stage);
        for (i, &m) in masks.iter().enumerate() {
            vals.extend(
                (0..4u8)
                    .filter(|c| m & (1 << c) != 0)
                    .map(|comp| Operand::Input {
                        input: i as u16,
                        comp,
                    }),
            );
        }
        let degree = |v: &Operand| -> usize {
            self.readers[self.ids.of(*v)]
                .iter()
                .map(|&k| self.lists[k as usize].len())
                .sum()
        };
        vals.sort_by_key(|v| std::cmp::Reverse(degree(v)));
        let banks = self.table.banks;
        let mut count = vec![0u32; banks];
        // Components of each input already given each bank: `landing[input * banks + b]`
        // (counted as they are coloured, not by a scan of every component per bank).
        let mut landing = vec![0u32; masks.len() * banks];
        for &v in &vals {
            let input = match v {
                Operand::Input { input, .. } => Some(input as usize),
                _ => None,
            };
            let excluded = self.excluded_banks(self.ids.of(v));
            let mut best: Option<(u32, u8)> = None;
            for b in 0..self.machine.register_banks as u8 {
                let landing = input.map_or(0, |i| landing[i * banks + b as usize]);
                if excluded & bank_bit(b) != 0
                    || landing >= self.machine.write_ports
                    || count[b as usize] >= self.machine.registers_per_bank
                {
                    continue;
                }
                if best.is_none_or(|k| count[b as usize] < k.0) {
                    best = Some((count[b as usize], b));
                }
            }
            let b = best.map_or_else(
                || {
                    (0..self.machine.register_banks as u8)
                        .min_by_key(|&b| count[b as usize])
                        .unwrap_or(0)
                },
                |k| k.1,
            );
            count[b as usize] += 1;
            self.set_bank(v, Some(b));
            if let Some(i) = input {
                landing[i * banks + b as usize] += 1;
            }
        }
        for v in vals {
            if is_preload(v) {
                let b = self.bank_of(v).unwrap_or(0);
                self.load[b as usize] += 1;
            } else {
                self.set_bank(v, None);
            }
        }
    }

    /// Banks for an input's components landing in `wrow`, each in turn taking the bank
    /// `pick_bank` prefers. `Ok(None)`: some component found no free write port; `Err`:
    /// some component can go in no bank at all, given the others' choices.
    pub(super) fn greedy_banks(
        &mut self,
        comps: &[Operand],
        wrow: usize,
    ) -> Result<Option<Vec<u8>>, (Operand, String)> {
        let mut chosen: Vec<u8> = Vec::new();
        let mut outcome = Ok(None);
        for &c in comps {
            match self.pick_bank(c, Some(wrow), &chosen) {
                Ok(Some(b)) => {
                    chosen.push(b);
                    // Tentatively, so that the next component avoids it if co-read.
                    self.set_bank(c, Some(b));
                }
                Ok(None) => break,
                Err(why) => {
                    outcome = Err((c, why));
                    break;
                }
            }
        }
        for &c in comps {
            self.set_bank(c, None);
        }
        if chosen.len() == comps.len() {
            outcome = Ok(Some(chosen));
        }
        outcome
    }

    /// Banks for an input's components landing in `wrow` where the greedy choice found
    /// none: early components taking the least loaded banks can leave a later one, read
    /// with values in most banks, nowhere to land although an assignment exists (the
    /// scheduler proptest found one: components allowed in 7, 5, 2 and 8 banks). A
    /// depth-first search, the component with the fewest banks left first, each trying
    /// banks in `pick_bank`'s order; which banks a component may take depends on where
    /// co-read components went, so they are recounted at every depth. `SEARCH_STEPS`
    /// bounds the work on wide machines where no assignment exists.
    pub(super) fn search_banks(&mut self, comps: &[Operand], wrow: usize) -> Option<Vec<u8>> {
        let mut chosen: Vec<Option<u8>> = vec![None; comps.len()];
        let mut steps = SEARCH_STEPS;
        let found = self.search_step(comps, wrow, &mut chosen, &mut steps);
        for &c in comps {
            self.set_bank(c, None);
        }
        found.then(|| chosen.iter().map(|b| b.unwrap_or(0)).collect())
    }

    fn search_step(
        &mut self,
        comps: &[Operand],
        wrow: usize,
        chosen: &mut [Option<u8>],
        steps: &mut u32,
    ) -> bool {
        // The unplaced component with the fewest candidate banks, and those banks.
        let mut next: Option<(usize, Vec<u8>)> = None;
        for (k, &c) in comps.iter().enumerate() {
            if chosen[k].is_some() {
                continue;
            }
            let excluded = self.excluded_banks(self.ids.of(c));
            let mut banks: Vec<u8> = (0..self.machine.register_banks as u8)
                .filter(|&b| {
                    let landing = chosen.iter().filter(|&&x| x == Some(b)).count() as u32;
                    excluded & bank_bit(b) == 0
                        && self.table.writes[wrow][b as usize] + landing < self.machine.write_ports
                })
                .collect();
            if next
                .as_ref()
                .is_none_or(|(_, best)| banks.len() < best.len())
            {
                banks.sort_by_key(|&b| self.bank_preference(b));
                next = Some((k, banks));
            }
        }
        let Some((k, banks)) = next else {
            return true;
        };
        for b in banks {
            if *steps == 0 {
                return false;
            }
            *steps -= 1;
            chosen[k] = Some(b);
            self.set_bank(comps[k], Some(b));
            if self.search_step(comps, wrow, chosen, steps) {
                return true;
            }
            chosen[k] = None;
            self.set_bank(comps[k], None);
        }
        false
    }

    /// [`Placer::place_preloads`], or its result for this stage from the memo.
    pub(super) fn remembered_preloads(&mut self, masks: &[u8]) {
        let Some(memo) = self.opts.preloads else {
            self.place_preloads(masks);
            return;
        };
        if let Some(kept) = memo
            .banks
            .borrow()
            .as_ref()
            .filter(|k| k.key.is_for(self.stage))
        {
            if cfg!(debug_assertions) {
                self.place_preloads(masks);
                assert!(
                    self.bank == kept.bank && self.load == kept.load,
                    "the preloads' banks depend on more than the stage and the machine"
                );
            }
            self.bank.clone_from(&kept.bank);
            self.recount_excluded();
            self.load.clone_from(&kept.load);
            return;
        }
        self.place_preloads(masks);
        *memo.banks.borrow_mut() = Some(PreloadBanks {
            key: StageKey::new(self.stage),
            bank: self.bank.clone(),
            load: self.load.clone(),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::super::facts::StageFacts;
    use super::super::Options;
    use super::*;
    use crate::machine::Machine;
    use crate::scalar::fixtures::{blend, inp, param};
    use crate::scalar::ScalarStage;
    use crate::sched::bounds::input_reads;

    fn placer<'a>(st: &'a ScalarStage, m: &'a Machine, facts: &'a StageFacts) -> Placer<'a> {
        Placer::new(st, m, Some(8), Options::PLAIN, facts)
    }

    #[test]
    fn preloads_get_banks_and_inputs_only_guide_them() {
        let (st, m) = (blend(), Machine::default());
        let facts = StageFacts::new(&st);
        let mut p = placer(&st, &m, &facts);
        p.place_preloads(&input_reads(&st));
        let preloads = preload_values(&st);
        assert!(preloads.iter().all(|&o| p.bank_of(o).is_some()));
        assert!((0..4).all(|c| p.bank_of(inp(0, c)).is_none()));
        assert_eq!(p.load.iter().sum::<u32>(), preloads.len() as u32);
        // The colouring reads only the stage and the machine (the memo relies on it).
        let mut again = placer(&st, &m, &facts);
        again.place_preloads(&input_reads(&st));
        assert!(again.bank == p.bank && again.load == p.load);
        assert!((0..4).all(|c| p.bank_of(param(0, c)).is_some()));
    }

    #[test]
    fn a_bank_full_of_co_read_operands_is_excluded() {
        let (st, m) = (blend(), Machine::default());
        let facts = StageFacts::new(&st);
        let mut p = placer(&st, &m, &facts);
        // Node 0 reads in0.r, in1.r and the constant: with one read port a bank per value.
        p.set_bank(inp(1, 0), Some(3));
        p.set_bank(Operand::Const(0), Some(5));
        let v = p.ids.of(inp(0, 0));
        assert_eq!(p.excluded_banks(v), bank_bit(3) | bank_bit(5));
        assert!(p.excluded(v, 3) && !p.excluded(v, 4));
    }

    /// The excluded banks kept by `put_bank` are those a scan of every reader finds,
    /// through random bank changes (and back to no bank), with one and two read ports,
    /// and after a recount.
    #[test]
    fn kept_exclusions_agree_with_a_scan_of_the_readers() {
        let st = blend();
        let facts = StageFacts::new(&st);
        let values = facts.ids.len();
        let mut seed = 12345u32;
        let mut below = |m: u32| {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) % m
        };
        for ports in [1, 2] {
            let m = Machine {
                read_ports: ports,
                ..Machine::default()
            };
            let mut p = placer(&st, &m, &facts);
            let mut seen = 0;
            for _ in 0..400 {
                let v = Value::new(below(values as u32) as usize);
                let b = below(m.register_banks + 2);
                p.put_bank(v, (b < m.register_banks).then_some(b as u8));
                for x in (0..values).map(Value::new) {
                    assert_eq!(p.excluded_banks(x), p.scan_excluded(x), "{x}");
                    seen += p.excluded_banks(x).count_ones();
                }
            }
            let kept: Vec<u64> = (0..values)
                .map(|x| p.excluded_banks(Value::new(x)))
                .collect();
            p.recount_excluded();
            let recounted: Vec<u64> = (0..values)
                .map(|x| p.excluded_banks(Value::new(x)))
                .collect();
            assert_eq!(kept, recounted);
            assert!(seen > 100, "{ports} ports: only {seen} exclusions seen");
        }
    }

    #[test]
    fn the_least_loaded_bank_with_a_free_write_port_wins() {
        let (st, m) = (blend(), Machine::default());
        let facts = StageFacts::new(&st);
        let mut p = placer(&st, &m, &facts);
        p.load = vec![3, 1, 2, 1, 4, 4, 4, 4];
        // Bank 1 is the least loaded, but its write port in row 2 is taken.
        p.table.writes[2][1] = m.write_ports;
        assert_eq!(p.pick_bank(Operand::Node(0), Some(2), &[]), Ok(Some(3)));
        // A write landing with it takes bank 3's port too.
        assert_eq!(p.pick_bank(Operand::Node(0), Some(2), &[3]), Ok(Some(2)));
        assert_eq!(p.pick_bank(Operand::Node(0), None, &[]), Ok(Some(1)));
    }

    #[test]
    fn an_inputs_components_land_through_distinct_write_ports() {
        let (st, m) = (blend(), Machine::default());
        let facts = StageFacts::new(&st);
        let mut p = placer(&st, &m, &facts);
        let comps: Vec<Operand> = (0..4).map(|c| inp(0, c)).collect();
        let chosen = p.greedy_banks(&comps, 1).unwrap().unwrap();
        let mut distinct = chosen.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), 4, "{chosen:?}");
        // Tentative choices are undone.
        assert!(comps.iter().all(|&c| p.bank_of(c).is_none()));
        // With all but three write ports of the row taken, no choice fits; the search
        // agrees.
        for b in 3..8 {
            p.table.writes[1][b] = m.write_ports;
        }
        assert_eq!(p.greedy_banks(&comps, 1), Ok(None));
        assert_eq!(p.search_banks(&comps, 1), None);
    }
}
