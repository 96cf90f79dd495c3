//! The instruction set, defined once.
//!
//! `scalar_ops!` below is the one list of the scalar operations the VLIW machine issues.
//! Each row gives an op's opcode name and byte, its mnemonic, arity, latency class,
//! whether its lowp result lies on the Q.13 grid (exact before the shift) and whether it
//! commutes bit for bit, then its meaning four ways:
//!
//! * `highp`: the f32 result over a lane vector (`exec::lanes::Lanes`): the portable
//!   executor runs it on `f32` (the scalar semantic functions of [`crate::ops::scalar`]),
//!   the AVX2 and AVX-512 executors on 8 and 16 lanes, and [`ScalarOp::eval`] (the
//!   constant folder) on one `f32`;
//! * `wide`: the exact lowp result in Q.26 from Q.13 operands (the i32 path);
//! * `narrow`: the lowp result in i16 with saturating ops over a lane vector
//!   (`exec::lowp::Narrow`), for ops on the grid (portable, and AVX-512BW), or `[]`;
//! * `bound`: the lowp error terms `(P, R, roundings)` of [`Tracked::of_op`] (the
//!   derivation is in [`crate::exec::lowp`]'s module doc).
//!
//! The table is the body of `scalar_table!`, expanded twice. Here, as `scalar_table!(meta)`,
//! it generates [`ScalarOp`] (a group row such as `Cmp(Cmp) { .. }` is one variant with a
//! payload), [`Opcode`] (the bytecode's byte for each op, the decoder and the mnemonics)
//! and the latency classes, naming nothing of the engines, so the instruction set sits at
//! the bottom of the crate (bytecode, ops and exec all import it). In `exec::semantics`, as
//! `scalar_table!(semantics)`, it generates each executor's dispatch, where the engines'
//! lane types are in scope: one `match` on the op outside the lane loop, each arm handing
//! the op's semantic function to the loop, so that every op gets its own monomorphic loop.
//! `docs/adding-an-op.md` says what else a new op needs.
//!
//! [`Tracked::of_op`]: crate::exec::lowp::Tracked::of_op

/// The kind of comparison, shared by colour and depth comparisons (its meaning is
/// [`Cmp::eval`], in [`crate::ops`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Cmp {
    Lt,
    Le,
    Gt,
    Ge,
    Eq,
    Ne,
}

/// SPEC section 3's latency classes: which of the machine's latencies an op waits.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LatencyClass {
    /// add, sub, min, max, abs, negate, compare, select, move.
    Simple,
    Multiply,
    MultiplyAdd,
}

macro_rules! scalar_ops {
    // A plain row: the variant `$name` and the opcode `$name`.
    (@munch $mode:ident [$($variant:tt)*] [$($row:tt)*]
        $name:ident = $byte:literal, $mn:literal, arity $arity:literal, $class:ident,
            grid $grid:literal, commutes $comm:literal,
            highp |$ha:tt, $hb:tt, $hc:tt| $highp:expr,
            wide |$wa:tt, $wb:tt, $wc:tt| $wide:expr,
            narrow [$($narrow:tt)*],
            bound |$ba:tt, $bb:tt, $bc:tt| $bound:expr;
        $($rest:tt)*
    ) => {
        $crate::isa::scalar_ops!(@munch $mode [$($variant)* $name,] [$($row)* {
            $name [ScalarOp::$name] $byte $mn $arity $class $grid $comm
            [$ha $hb $hc] [$highp] [$wa $wb $wc] [$wide] [$($narrow)*] [$ba $bb $bc] [$bound]
        }] $($rest)*);
    };
    // A group: the variant `$group($payload)`, one opcode per value `$payload::$name`.
    (@munch $mode:ident [$($variant:tt)*] [$($row:tt)*]
        $group:ident($payload:ident) {
            $($name:ident = $byte:literal, $mn:literal, arity $arity:literal, $class:ident,
                grid $grid:literal, commutes $comm:literal,
                highp |$ha:tt, $hb:tt, $hc:tt| $highp:expr,
                wide |$wa:tt, $wb:tt, $wc:tt| $wide:expr,
                narrow [$($narrow:tt)*],
                bound |$ba:tt, $bb:tt, $bc:tt| $bound:expr;)*
        }
        $($rest:tt)*
    ) => {
        $crate::isa::scalar_ops!(@munch $mode [$($variant)* $group($payload),] [$($row)* $({
            $name [ScalarOp::$group($payload::$name)] $byte $mn $arity $class $grid $comm
            [$ha $hb $hc] [$highp] [$wa $wb $wc] [$wide] [$($narrow)*] [$ba $bb $bc] [$bound]
        })*] $($rest)*);
    };
    (@narrow $l:ident $v:ident []) => {
        // Off the grid: never narrow (`QOp::new` asks `on_lowp_grid`).
        ()
    };
    (@narrow $l:ident $v:ident [|$x:tt, $y:tt, $m:tt| $e:expr]) => {
        $l.run(|$x: $v, $y: $v, $m: $v| $e)
    };
    (@has_narrow []) => { false };
    (@has_narrow [$($t:tt)+]) => { true };
    (@munch meta [$($variant:tt)*] [$({
        $name:ident [$($op:tt)*] $byte:literal $mn:literal $arity:literal $class:ident
        $grid:literal $comm:literal
        [$ha:tt $hb:tt $hc:tt] [$highp:expr] [$wa:tt $wb:tt $wc:tt] [$wide:expr]
        [$($narrow:tt)*] [$ba:tt $bb:tt $bc:tt] [$bound:expr]
    })*]) => {
        /// One component's operation on the VLIW machine. Operand order is as for
        /// [`crate::Op`]; `Mov` copies a value (moves between banks, pass-through results).
        ///
        /// The decomposition of stack ops into these is exact: `lerp` is `sub(1, t)`, two
        /// `mul`s and an `add`; `dot3` is `mul, mul, add, mul, add`; `complement` and `not`
        /// are `sub(1, a)`; `and`/`or` are `min`/`max`. Each scalar op performs exactly one
        /// rounded f32 operation (two for `mad`), so the raw results are the same bits the
        /// vector form computes.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum ScalarOp {
            $($variant)*
        }

        /// One scalar operation of a bundle, as the bytecode stores it (its byte).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u8)]
        pub enum Opcode {
            $($name = $byte,)*
        }

        impl ScalarOp {
            /// How many scalar ops there are.
            pub const COUNT: usize = [$($byte),*].len();

            /// Every scalar op, in byte order.
            pub const ALL: [ScalarOp; ScalarOp::COUNT] = [$($($op)*,)*];

            /// Number of source operands.
            pub fn arity(self) -> usize {
                match self {
                    $($($op)* => $arity,)*
                }
            }

            /// The mnemonic (the bytecode's and the schedule's).
            pub fn name(self) -> &'static str {
                match self {
                    $($($op)* => $mn,)*
                }
            }

            /// Which latency class of the machine the op belongs to.
            pub fn latency_class(self) -> LatencyClass {
                match self {
                    $($($op)* => LatencyClass::$class,)*
                }
            }

            /// Whether lowp's exact result lies on the Q.13 grid (before the shift): then
            /// a finish with a shift `>= 0` adds no rounding, and the op runs in i16.
            pub fn on_lowp_grid(self) -> bool {
                match self {
                    $($($op)* => $grid,)*
                }
            }

            /// Whether the op is commutative in its first two operands *bit for bit*
            /// (IEEE addition, multiplication and equality tests are; x86-style min/max
            /// are not, because of NaN and signed zeros).
            pub fn is_commutative(self) -> bool {
                match self {
                    $($($op)* => $comm,)*
                }
            }

            /// The opcode performing the op.
            pub fn opcode(self) -> Opcode {
                match self {
                    $($($op)* => Opcode::$name,)*
                }
            }

        }

        impl Opcode {
            /// Every opcode, in byte order.
            pub const ALL: &'static [Opcode] = &[$(Opcode::$name,)*];

            /// Decode a byte; `None` for an unassigned one (a decode error).
            pub fn from_byte(b: u8) -> Option<Opcode> {
                match b {
                    $($byte => Some(Opcode::$name),)*
                    _ => None,
                }
            }

            pub fn mnemonic(self) -> &'static str {
                match self {
                    $(Opcode::$name => $mn,)*
                }
            }

            pub fn from_mnemonic(s: &str) -> Option<Opcode> {
                match s {
                    $($mn => Some(Opcode::$name),)*
                    _ => None,
                }
            }

            /// Number of source registers.
            pub fn arity(self) -> usize {
                match self {
                    $(Opcode::$name => $arity,)*
                }
            }

            /// The semantic operation this opcode performs.
            pub fn scalar_op(self) -> ScalarOp {
                match self {
                    $(Opcode::$name => $($op)*,)*
                }
            }

            /// The opcode performing `op` (every scalar op has one).
            pub fn from_scalar_op(op: ScalarOp) -> Opcode {
                op.opcode()
            }

            /// Which latency class of the machine the opcode belongs to.
            pub fn latency_class(self) -> LatencyClass {
                self.scalar_op().latency_class()
            }
        }
    };
    (@munch semantics [$($variant:tt)*] [$({
        $name:ident [$($op:tt)*] $byte:literal $mn:literal $arity:literal $class:ident
        $grid:literal $comm:literal
        [$ha:tt $hb:tt $hc:tt] [$highp:expr] [$wa:tt $wb:tt $wc:tt] [$wide:expr]
        [$($narrow:tt)*] [$ba:tt $bb:tt $bc:tt] [$bound:expr]
    })*]) => {
        impl ScalarOp {
            /// Hand the op's highp semantic function over lane vectors `V` to the loop `l`.
            #[inline(always)]
            pub(crate) fn highp<V: Lanes, L: HighpLoop<V>>(self, l: L) {
                match self {
                    $($($op)* => l.run(|$ha: V, $hb: V, $hc: V| $highp),)*
                }
            }

            /// Hand the op's exact lowp function (Q.13 operands, Q.26 result) to `l`.
            #[inline(always)]
            pub(crate) fn lowp_wide<L: WideLoop>(self, l: L) {
                match self {
                    $($($op)* => l.run(|$wa: i16, $wb: i16, $wc: i16| -> i32 { $wide }),)*
                }
            }

            /// Hand the op's i16 function over lane vectors `V` to `l`; nothing for an
            /// op off the grid.
            #[inline(always)]
            pub(crate) fn lowp_narrow<V: Narrow, L: NarrowLoop<V>>(self, l: L) {
                match self {
                    $($($op)* => $crate::isa::scalar_ops!(@narrow l V [$($narrow)*]),)*
                }
            }

            /// Whether the op has an i16 function (the ops on the grid, and only those).
            #[cfg(test)]
            fn has_lowp_narrow(self) -> bool {
                match self {
                    $($($op)* => $crate::isa::scalar_ops!(@has_narrow [$($narrow)*]),)*
                }
            }

            /// The op's lowp error terms on operands bounded by `a`, `b`, `c`: the error
            /// `P` of the exact result, the magnitude `R` of highp's raw result, and how
            /// many times highp rounds.
            pub(crate) fn lowp_bound(self, a: Tracked, b: Tracked, c: Tracked) -> (f64, f64, f64) {
                match self {
                    $($($op)* => {
                        let ($ba, $bb, $bc) = (a, b, c);
                        $bound
                    })*
                }
            }
        }
    };
    (mode $mode:ident; $($table:tt)*) => {
        $crate::isa::scalar_ops!(@munch $mode [] [] $($table)*);
    };
}
pub(crate) use scalar_ops;

// The table. Bytes are the bytecode format's (SPEC section 4) and never change; a new op
// takes the next free byte. `$mode` is `meta` (here) or `semantics` (exec::semantics).
macro_rules! scalar_table {
    ($mode:ident) => {
        $crate::isa::scalar_ops! { mode $mode;
        Mov = 0, "mov", arity 1, Simple, grid true, commutes false,
            highp |a, _, _| a,
            wide |a, _, _| wide(a),
            narrow [|x, _, _| x],
            bound |a, _, _| lipschitz!(a);
        Add = 1, "add", arity 2, Simple, grid true, commutes true,
            highp |a, b, _| a.add(b),
            wide |a, b, _| (a as i32 + b as i32) << FRAC_BITS,
            narrow [|x, y, _| x.add_sat(y)],
            bound |a, b, _| (a.err + b.err, a.mag + b.mag, 1.0);
        Sub = 2, "sub", arity 2, Simple, grid true, commutes false,
            highp |a, b, _| a.sub(b),
            wide |a, b, _| (a as i32 - b as i32) << FRAC_BITS,
            narrow [|x, y, _| x.sub_sat(y)],
            bound |a, b, _| (a.err + b.err, a.mag + b.mag, 1.0);
        Mul = 3, "mul", arity 2, Multiply, grid false, commutes true,
            highp |a, b, _| a.mul(b),
            wide |a, b, _| a as i32 * b as i32,
            narrow [],
            bound |a, b, _| (a.mag * b.err + b.mag * a.err + a.err * b.err, a.mag * b.mag, 1.0);
        Mad = 4, "mad", arity 3, MultiplyAdd, grid false, commutes false,
            highp |a, b, c| a.mul(b).add(c),
            wide |a, b, c| a as i32 * b as i32 + wide(c),
            narrow [],
            bound |a, b, c| (
                a.mag * b.err + b.mag * a.err + a.err * b.err + c.err,
                a.mag * b.mag + c.mag,
                2.0,
            );
        Neg = 5, "neg", arity 1, Simple, grid true, commutes false,
            highp |a, _, _| a.neg(),
            wide |a, _, _| -wide(a),
            narrow [|x, _, _| x.neg_sat()],
            bound |a, _, _| lipschitz!(a);
        Min = 6, "min", arity 2, Simple, grid true, commutes false,
            highp |a, b, _| a.min(b),
            wide |a, b, _| wide(Ord::min(a, b)),
            narrow [|x, y, _| x.min(y)],
            bound |a, b, _| lipschitz!(a, b);
        Max = 7, "max", arity 2, Simple, grid true, commutes false,
            highp |a, b, _| a.max(b),
            wide |a, b, _| wide(Ord::max(a, b)),
            narrow [|x, y, _| x.max(y)],
            bound |a, b, _| lipschitz!(a, b);
        Abs = 8, "abs", arity 1, Simple, grid true, commutes false,
            highp |a, _, _| a.abs(),
            wide |a, _, _| wide(a).abs(),
            narrow [|x, _, _| x.abs_sat()],
            bound |a, _, _| lipschitz!(a);
        Cmp(Cmp) {
            Lt = 9, "lt", arity 2, Simple, grid true, commutes false,
                highp |a, b, _| a.cmp(b, Cmp::Lt),
                wide |a, b, _| truth_wide(a < b),
                narrow [|x, y, _| x.cmp(y, Cmp::Lt)],
                bound |a, b, _| flips!(a, b);
            Le = 10, "le", arity 2, Simple, grid true, commutes false,
                highp |a, b, _| a.cmp(b, Cmp::Le),
                wide |a, b, _| truth_wide(a <= b),
                narrow [|x, y, _| x.cmp(y, Cmp::Le)],
                bound |a, b, _| flips!(a, b);
            Gt = 11, "gt", arity 2, Simple, grid true, commutes false,
                highp |a, b, _| a.cmp(b, Cmp::Gt),
                wide |a, b, _| truth_wide(a > b),
                narrow [|x, y, _| x.cmp(y, Cmp::Gt)],
                bound |a, b, _| flips!(a, b);
            Ge = 12, "ge", arity 2, Simple, grid true, commutes false,
                highp |a, b, _| a.cmp(b, Cmp::Ge),
                wide |a, b, _| truth_wide(a >= b),
                narrow [|x, y, _| x.cmp(y, Cmp::Ge)],
                bound |a, b, _| flips!(a, b);
            Eq = 13, "eq", arity 2, Simple, grid true, commutes true,
                highp |a, b, _| a.cmp(b, Cmp::Eq),
                wide |a, b, _| truth_wide(a == b),
                narrow [|x, y, _| x.cmp(y, Cmp::Eq)],
                bound |a, b, _| flips!(a, b);
            Ne = 14, "ne", arity 2, Simple, grid true, commutes true,
                highp |a, b, _| a.cmp(b, Cmp::Ne),
                wide |a, b, _| truth_wide(a != b),
                narrow [|x, y, _| x.cmp(y, Cmp::Ne)],
                bound |a, b, _| flips!(a, b);
        }
        // `a` where `m > 0`, else `b`; an error in `m` may flip it (a <-> b).
        Select = 15, "select", arity 3, Simple, grid true, commutes false,
            highp |a, b, m| a.select(b, m),
            wide |a, b, m| wide(if m > 0 { a } else { b }),
            narrow [|x, y, m| x.select(y, m)],
            bound |a, b, m| (
                a.err.max(b.err) + if m.err > 0.0 { a.mag + b.mag } else { 0.0 },
                a.mag.max(b.mag),
                0.0,
            );
        }
    };
}
pub(crate) use scalar_table;

scalar_table!(meta);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_agree() {
        for (i, &op) in Opcode::ALL.iter().enumerate() {
            assert_eq!(op as u8 as usize, i);
            assert_eq!(Opcode::from_byte(op as u8), Some(op));
            assert_eq!(Opcode::from_mnemonic(op.mnemonic()), Some(op));
            assert_eq!(Opcode::from_scalar_op(op.scalar_op()), op);
            assert_eq!(op.arity(), op.scalar_op().arity());
            assert_eq!(op.mnemonic(), op.scalar_op().name());
            assert_eq!(ScalarOp::ALL[i], op.scalar_op());
        }
        assert_eq!(ScalarOp::ALL.len(), Opcode::ALL.len());
    }

    /// Every byte is an opcode of the table or a decode error: nothing falls back to
    /// another op.
    #[test]
    fn unassigned_bytes_decode_to_nothing() {
        for b in 0..=u8::MAX {
            match Opcode::from_byte(b) {
                Some(op) => assert_eq!(op as u8, b),
                None => assert!(b as usize >= Opcode::ALL.len()),
            }
        }
    }

    /// The bytes are the bytecode format's: they never change.
    #[test]
    fn the_bytes_are_the_formats() {
        let names: Vec<&str> = Opcode::ALL.iter().map(|o| o.mnemonic()).collect();
        assert_eq!(
            names,
            [
                "mov", "add", "sub", "mul", "mad", "neg", "min", "max", "abs", "lt", "le", "gt",
                "ge", "eq", "ne", "select"
            ]
        );
    }
}
