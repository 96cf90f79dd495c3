//! The inputs of a stage fetched into Q2.13 lanes through the fixed-point methods of
//! [`BatchInputs`], with the f32 coordinates a sampler takes gathered once per set.

use std::ops::Range;

use super::q13::{dequantize_lane, quantize_lane, QLane, QLanes4, ONE};
use crate::exec::load::{CoordSlots, Fetch};
use crate::exec::{BatchInputs, Lanes4, BATCH};

/// Make `coords` hold coordinates `c`. An interpolated set already held is not fetched
/// again; slots are always read (an input of this stage may have reused them).
#[inline(always)]
fn gather(
    slots: &[QLane],
    c: CoordSlots,
    inputs: &dyn BatchInputs,
    frags: Range<usize>,
    coords: &mut Lanes4,
    held: &mut Option<u32>,
) {
    match c {
        CoordSlots::Set(k) => {
            if *held != Some(k) {
                inputs.coord_set(k, frags, coords);
                *held = Some(k);
            }
        }
        CoordSlots::Slots(s) => {
            for i in 0..4 {
                dequantize_lane(
                    slots.get(s[i] as usize).unwrap_or(&slots[0]),
                    &mut coords[i],
                );
            }
            *held = None;
        }
    }
}

/// Fetch one input into `qtmp` in Q2.13, through the fixed-point input methods. Depths,
/// which have no Q2.13 form, come through clamped like colours: such programs are not
/// lowp-eligible.
#[inline(always)]
pub(super) fn fetch(
    f: Fetch,
    slots: &[QLane],
    inputs: &dyn BatchInputs,
    frags: Range<usize>,
    (coords, held): (&mut Lanes4, &mut Option<u32>),
    tmp: &mut Lanes4,
    qtmp: &mut QLanes4,
) {
    match f {
        Fetch::Texture {
            tex,
            depth,
            coords: c,
        } => {
            gather(slots, c, inputs, frags.clone(), coords, held);
            if depth {
                inputs.sample_depth(tex, coords.each_ref(), frags, &mut tmp[0]);
                quantize_lane(&tmp[0], &mut qtmp[0]);
            } else {
                inputs.sample_q(tex, coords.each_ref(), frags, qtmp);
            }
        }
        // The f32 coordinates `held` are left as they are for the samples after this.
        Fetch::TexCoord(CoordSlots::Set(k)) => inputs.coord_set_q(k, frags, qtmp),
        // Already Q2.13: `quantize(dequantize(q))` is the clamp.
        Fetch::TexCoord(CoordSlots::Slots(s)) => {
            for (d, &s) in qtmp.iter_mut().zip(&s) {
                let src = slots.get(s as usize).unwrap_or(&slots[0]);
                for (d, &q) in d.iter_mut().zip(src) {
                    *d = q.clamp(-ONE, ONE);
                }
            }
        }
        Fetch::Depth(c) => {
            gather(slots, c, inputs, frags, coords, held);
            for i in 0..BATCH {
                tmp[0][i] = coords[2][i] / coords[3][i];
            }
            quantize_lane(&tmp[0], &mut qtmp[0]);
        }
        Fetch::Lighting(l) => inputs.light_q(l, frags, qtmp),
        Fetch::Color => inputs.color_q(frags, qtmp),
    }
}
