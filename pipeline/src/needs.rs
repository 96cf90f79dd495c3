//! What a bound shader reads, derived once from the static checks, and the per-vertex
//! layout of exactly those attributes.
//!
//! A coordinate set is needed when some stage reads it (`texture T K`, `texcoord K`,
//! `depth K`) before a `texgen` has rebound it; a light when some stage reads `lighting L`;
//! the vertex colour when some stage reads `color`. Nothing else is computed at the
//! vertices, interpolated or gathered into a batch.

use texshade_vm::check::{Input, ProgramInfo};
use texshade_vm::{Item, Program, TexId};

#[derive(Clone, Debug, PartialEq, Default)]
pub struct Needs {
    /// Absolute coordinate sets read as interpolated, ascending.
    pub coord_sets: Vec<u32>,
    /// Absolute light indices, ascending.
    pub lights: Vec<u32>,
    pub color: bool,
    /// Textures that need a level of detail (trilinear), with the interpolated set their
    /// first such lookup reads; its derivatives give the LOD.
    pub lod: Vec<(TexId, u32)>,
    /// Sets of `coord_sets` that only texture lookups read: their `r` component is never
    /// read (a 2D lookup reads s, t and q), so it is neither interpolated nor stored.
    pub r_unread: Vec<u32>,
}

impl Needs {
    /// `wants_lod(tex)` tells whether the texture bound to `tex` is mipmapped.
    pub fn of(program: &Program, info: &ProgramInfo, wants_lod: impl Fn(TexId) -> bool) -> Needs {
        let mut needs = Needs::default();
        let mut rebound: Vec<u32> = Vec::new();
        let mut r_read: Vec<u32> = Vec::new();
        for item in &program.items {
            match item {
                Item::TexGen(tg) => {
                    rebound.extend(tg.set..tg.set.saturating_add(tg.count));
                }
                Item::Stage(id) => {
                    let Some(stage) = info.stages.get(id.0 as usize) else {
                        continue;
                    };
                    for input in &stage.inputs {
                        let set = match *input {
                            Input::Texture { tex, set } => {
                                if !rebound.contains(&set)
                                    && wants_lod(tex)
                                    && !needs.lod.iter().any(|&(t, _)| t == tex)
                                {
                                    needs.lod.push((tex, set));
                                }
                                Some(set)
                            }
                            Input::TexCoord(set) | Input::Depth(set) => {
                                if !rebound.contains(&set) {
                                    r_read.push(set);
                                }
                                Some(set)
                            }
                            Input::Lighting(l) => {
                                needs.lights.push(l);
                                None
                            }
                            Input::Color => {
                                needs.color = true;
                                None
                            }
                        };
                        if let Some(set) = set {
                            if !rebound.contains(&set) {
                                needs.coord_sets.push(set);
                            }
                        }
                    }
                }
            }
        }
        for v in [&mut needs.coord_sets, &mut needs.lights] {
            v.sort_unstable();
            v.dedup();
        }
        needs.r_unread = needs
            .coord_sets
            .iter()
            .copied()
            .filter(|s| !r_read.contains(s))
            .collect();
        needs
    }

    /// Where each needed attribute lives among a vertex's varyings (4 floats each).
    pub fn layout(&self) -> Layout {
        let mut offset = 0;
        let mut take = || {
            let o = offset;
            offset += 4;
            o
        };
        let coords = self.coord_sets.iter().map(|&s| (s, take())).collect();
        let lights = self.lights.iter().map(|&l| (l, take())).collect();
        let color = self.color.then(&mut take);
        Layout {
            coords,
            lights,
            color,
            stride: offset,
        }
    }
}

/// Offsets of the needed attributes in a vertex's varyings; `stride` floats per vertex.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Layout {
    pub coords: Vec<(u32, usize)>,
    pub lights: Vec<(u32, usize)>,
    pub color: Option<usize>,
    pub stride: usize,
}

impl Layout {
    pub fn coord_offset(&self, set: u32) -> Option<usize> {
        self.coords
            .iter()
            .find(|&&(s, _)| s == set)
            .map(|&(_, o)| o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use texshade_compiler::front::builder::ProgramBuilder;
    use texshade_vm::Limits;

    #[test]
    fn needs_follow_the_inputs_and_skip_rebound_sets() {
        let mut b = ProgramBuilder::new();
        {
            let mut s = b.shader("first");
            s.texture("bump", 0).lighting(1).modulate();
        }
        b.texgen("first", 2, 1);
        {
            let mut s = b.shader("second");
            s.texture("env", 2).color().modulate().texcoord(3).add();
        }
        let (p, info) = b.finish_with(&Limits::default()).unwrap();
        let bump = p.find_texture("bump").unwrap();
        let needs = Needs::of(&p, &info, |_| true);
        assert_eq!(needs.coord_sets, vec![0, 3]);
        assert_eq!(needs.lights, vec![1]);
        assert!(needs.color);
        // Set 0 is only looked up (no r); set 3 is read whole by `texcoord`.
        assert_eq!(needs.r_unread, vec![0]);
        // env reads only the rebound set 2: no LOD from interpolation.
        assert_eq!(needs.lod, vec![(bump, 0)]);
        let layout = needs.layout();
        assert_eq!(layout.stride, 16);
        assert_eq!(layout.coord_offset(3), Some(4));
        assert_eq!(layout.color, Some(12));
    }
}
