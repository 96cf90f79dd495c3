//! What a bound shader reads, derived once from the static checks, and the per-vertex
//! layout of exactly those attributes.
//!
//! A coordinate set is needed when some stage reads it (`texture T K`, `texcoord K`,
//! `depth K`) before a `texgen` has rebound it; a light when some stage reads `lighting L`;
//! the vertex colour when some stage reads `color`. Nothing else is computed at the
//! vertices, interpolated or gathered into a batch.

use texshade_compiler::scalar::{CoordSource, ScalarProgram};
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
    /// The components of each attribute the compiled program reads, where known
    /// ([`Needs::read_components`]); a component outside them is neither interpolated nor
    /// stored (its column stays empty, which the engines read as 0).
    pub read: Option<ReadMasks>,
}

/// Bit `k` set: component `k` of the attribute is read by some live scalar operation or
/// output of the compiled program (after its exact optimisations: dead components are
/// gone, so the colour cannot depend on the others).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ReadMasks {
    pub coords: Vec<(u32, u8)>,
    pub lights: Vec<(u32, u8)>,
    pub color: u8,
}

impl ReadMasks {
    fn add(list: &mut Vec<(u32, u8)>, key: u32, mask: u8) {
        match list.iter_mut().find(|(k, _)| *k == key) {
            Some((_, m)) => *m |= mask,
            None => list.push((key, mask)),
        }
    }

    fn of(list: &[(u32, u8)], key: u32) -> u8 {
        list.iter().find(|(k, _)| *k == key).map_or(0, |&(_, m)| m)
    }

    pub fn coord(&self, set: u32) -> u8 {
        Self::of(&self.coords, set)
    }

    pub fn light(&self, light: u32) -> u8 {
        Self::of(&self.lights, light)
    }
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

    /// The components of each attribute that `scalar` (the program's lowered form, as
    /// [`texshade_compiler::scalarise::lower`] makes it) reads: a light's, the colour's and
    /// a `texcoord`'s as its live operations read them; a lookup's coordinates as the
    /// sampler reads them (`(s, t, q)`, or `(s, t, r)` where `direction(tex)`: a cube or
    /// paraboloid map); a `depth` input's whole.
    pub fn read_components(&mut self, scalar: &ScalarProgram, direction: impl Fn(TexId) -> bool) {
        let mut m = ReadMasks::default();
        for input in scalar.stages.iter().flat_map(|s| &s.inputs) {
            let interpolated = match input.coords {
                Some(CoordSource::Interpolated(set)) => Some(set),
                _ => None,
            };
            match (input.input, interpolated) {
                (Input::Lighting(l), _) => ReadMasks::add(&mut m.lights, l, input.used),
                (Input::Color, _) => m.color |= input.used,
                (Input::TexCoord(_), Some(set)) => ReadMasks::add(&mut m.coords, set, input.used),
                (Input::Depth(_), Some(set)) => ReadMasks::add(&mut m.coords, set, 0b1111),
                (Input::Texture { tex, .. }, Some(set)) => {
                    let mask = if direction(tex) { 0b0111 } else { 0b1011 };
                    ReadMasks::add(&mut m.coords, set, mask);
                }
                _ => {}
            }
        }
        self.read = Some(m);
    }

    /// Whether component `k` of coordinate set `set` is interpolated: as the masks say,
    /// or without them every component but an unread `r`.
    pub fn coord_read(&self, set: u32, k: usize) -> bool {
        match &self.read {
            Some(m) => m.coord(set) & (1 << k) != 0,
            None => !(k == 2 && self.r_unread.contains(&set)),
        }
    }

    /// Whether component `k` of light `light` is interpolated.
    pub fn light_read(&self, light: u32, k: usize) -> bool {
        self.read
            .as_ref()
            .is_none_or(|m| m.light(light) & (1 << k) != 0)
    }

    /// Whether component `k` of the vertex colour is interpolated.
    pub fn color_read(&self, k: usize) -> bool {
        self.read.as_ref().is_none_or(|m| m.color & (1 << k) != 0)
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

    #[test]
    fn read_components_follow_the_live_operations() {
        let mut b = ProgramBuilder::new();
        {
            // Light 0's alpha is overwritten, the colour's blue swizzled away, set 1 read
            // whole by `texcoord`, set 0 only looked up, set 2 looked up by direction.
            let mut s = b.shader("s");
            s.lighting(0)
                .constant4(0.0, 0.0, 0.0, 1.0)
                .mask("a")
                .color()
                .swizzle("rgrg")
                .modulate()
                .texture("a", 0)
                .modulate()
                .texture("env", 2)
                .modulate()
                .texcoord(1)
                .add();
        }
        let (p, info) = b.finish_with(&Limits::default()).unwrap();
        let env = p.find_texture("env").unwrap();
        let mut needs = Needs::of(&p, &info, |_| false);
        let (scalar, _) = texshade_compiler::scalarise::lower(&p).unwrap();
        needs.read_components(&scalar, |t| t == env);
        let m = needs.read.clone().unwrap();
        assert_eq!(m.color, 0b0011);
        assert_eq!(m.coord(0), 0b1011);
        assert_eq!(m.coord(1), 0b1111);
        assert_eq!(m.coord(2), 0b0111);
        assert!(needs.coord_read(0, 3) && !needs.coord_read(0, 2));
        assert!(!needs.coord_read(2, 3) && needs.coord_read(2, 2));
        assert!(!needs.color_read(2) && needs.color_read(1));
        // Without masks every component is read but r where `r_unread` says.
        needs.read = None;
        assert!(needs.color_read(2) && needs.light_read(0, 3));
        assert!(!needs.coord_read(2, 2) && needs.coord_read(1, 2));
    }
}
