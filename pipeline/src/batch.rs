//! The fragment batch: what the rasteriser hands a shading engine, structure of arrays.
//!
//! # Layout
//!
//! A batch holds `len` fragments of one tile that share one bound shader. Row `i` of every
//! column belongs to fragment `i`. Each attribute component is its own `Vec<f32>` of
//! length `len`, so a batched engine reads a column with unit stride:
//!
//! * `x`, `y`: window pixel (y up), for diagnostics and dithering; `depth`: window z.
//! * `coords[k]`: coordinate set `k` (absolute index) as `[s, t, r, q]` columns, `Some`
//!   only for the sets the shader reads interpolated (see [`crate::needs::Needs`]).
//! * `lights[l]`: the primary colour E_l of light `l` as `[r, g, b, a]` columns, `Some`
//!   only for the lights the shader reads.
//! * `color`: the interpolated vertex colour, when the shader reads `color`.
//! * `lod[t]`: the level of detail of texture `t` (a [`texshade_vm::TexId`] index), for
//!   the mipmapped textures only.
//!
//! Columns the shader does not read are `None` and cost nothing. An engine reading one
//! anyway gets zeros (the naive engine does), which the pipeline's scene checks rule out.

/// Four columns: one `Vec<f32>` per component.
pub type Columns4 = [Vec<f32>; 4];

#[derive(Clone, Debug, Default, PartialEq)]
pub struct FragmentBatch {
    pub len: usize,
    pub x: Vec<u32>,
    pub y: Vec<u32>,
    pub depth: Vec<f32>,
    pub coords: Vec<Option<Columns4>>,
    pub lights: Vec<Option<Columns4>>,
    pub color: Option<Columns4>,
    pub lod: Vec<Option<Vec<f32>>>,
}

fn columns(capacity: usize) -> Columns4 {
    std::array::from_fn(|_| Vec::with_capacity(capacity))
}

fn slot(v: &mut Vec<Option<Columns4>>, i: usize, capacity: usize) {
    if v.len() <= i {
        v.resize(i + 1, None);
    }
    v[i] = Some(columns(capacity));
}

impl FragmentBatch {
    /// An empty batch with the columns `needs` asks for (and `textures` texture slots).
    pub fn with_needs(
        needs: &crate::needs::Needs,
        textures: usize,
        capacity: usize,
    ) -> FragmentBatch {
        let mut b = FragmentBatch {
            x: Vec::with_capacity(capacity),
            y: Vec::with_capacity(capacity),
            depth: Vec::with_capacity(capacity),
            ..FragmentBatch::default()
        };
        for &s in &needs.coord_sets {
            slot(&mut b.coords, s as usize, capacity);
        }
        for &l in &needs.lights {
            slot(&mut b.lights, l as usize, capacity);
        }
        if needs.color {
            b.color = Some(columns(capacity));
        }
        b.lod = vec![None; textures];
        for &(t, _) in &needs.lod {
            if let Some(col) = b.lod.get_mut(t.0 as usize) {
                *col = Some(Vec::with_capacity(capacity));
            }
        }
        b
    }

    /// Drop every row, keeping the columns and their capacity.
    pub fn clear(&mut self) {
        self.len = 0;
        self.x.clear();
        self.y.clear();
        self.depth.clear();
        let all = self
            .coords
            .iter_mut()
            .chain(self.lights.iter_mut())
            .chain(std::iter::once(&mut self.color));
        for cols in all.flatten() {
            cols.iter_mut().for_each(Vec::clear);
        }
        self.lod.iter_mut().flatten().for_each(Vec::clear);
    }

    /// Component values of row `i` of four columns, zeros when the columns are absent.
    pub fn row4(cols: Option<&Columns4>, i: usize) -> [f32; 4] {
        match cols {
            Some(c) => std::array::from_fn(|k| c[k].get(i).copied().unwrap_or(0.0)),
            None => [0.0; 4],
        }
    }

    pub fn coord(&self, set: u32, i: usize) -> [f32; 4] {
        Self::row4(self.coords.get(set as usize).and_then(Option::as_ref), i)
    }

    pub fn light(&self, light: u32, i: usize) -> [f32; 4] {
        Self::row4(self.lights.get(light as usize).and_then(Option::as_ref), i)
    }

    pub fn vertex_color(&self, i: usize) -> [f32; 4] {
        Self::row4(self.color.as_ref(), i)
    }

    pub fn texture_lod(&self, tex: usize, i: usize) -> f32 {
        self.lod
            .get(tex)
            .and_then(Option::as_ref)
            .and_then(|c| c.get(i).copied())
            .unwrap_or(0.0)
    }
}
