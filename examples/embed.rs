//! Figure 2 of the paper from shader text to pixels, as an embedder writes it:
//! `cargo run --example embed [-- SHADER [OUT.ppm]]`.

use texshade::{FragmentInputs, Machine, Shader, TexId};

/// Figure 2 in the concise form (the paper's listing, `tests/shaders/fig2.paper`, works too).
const FIG2: &str = include_str!("../tests/shaders/fig2.tsh");
const SIZE: usize = 64;

/// Pixel `i` of a SIZE x SIZE image: coordinate set 0 is the position, set 1 the position
/// turned a quarter; textures `a`..`d` are procedural patterns of their coordinates.
struct Pixel(usize);

impl FragmentInputs for Pixel {
    fn sample(&self, tex: TexId, c: [f32; 4]) -> [f32; 4] {
        let wave = |f: f32| (f * (c[0] + 2.0 * c[1])).sin() * 0.5 + 0.5;
        match tex.0 {
            0 => [wave(9.0), wave(5.0), 1.0 - c[0], 1.0],
            1 => [c[1], 0.8, wave(3.0), 1.0],
            _ => [wave(7.0), c[0], c[1], 1.0],
        }
    }
    fn coord_set(&self, set: u32) -> [f32; 4] {
        let (x, y) = ((self.0 % SIZE) as f32, (self.0 / SIZE) as f32);
        let (s, t) = if set == 0 {
            (x, y)
        } else {
            (y, SIZE as f32 - x)
        };
        [s / SIZE as f32, t / SIZE as f32, 0.0, 1.0]
    }
    fn light(&self, _light: u32) -> [f32; 4] {
        [0.125, 0.1, 0.08, 1.0] // Figure 2 scales by 2^3 at the end
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (path, text) = match args.next() {
        Some(path) => (path.clone(), std::fs::read_to_string(path)?),
        None => ("fig2.tsh".into(), FIG2.to_string()),
    };
    let shader = Shader::compile(&text, &Machine::default()).map_err(|e| e.render(&path))?;
    let r = shader.report();
    println!(
        "{path}: II {} (bound {}), {} cycles, {} registers",
        r.ii, r.ii_lower_bound, r.length, r.registers
    );

    let image = shader.shade(SIZE * SIZE, Pixel);
    for i in [0, SIZE + 1, SIZE * SIZE / 2 + SIZE / 3, SIZE * SIZE - 1] {
        let [r, g, b, a] = image[i];
        println!(
            "pixel ({:2}, {:2}): {r:.6} {g:.6} {b:.6} {a:.6}",
            i % SIZE,
            i / SIZE
        );
    }
    for (i, colour) in image.iter().enumerate() {
        let naive = shader.interpret(&Pixel(i))?.0;
        assert_eq!(
            colour.map(f32::to_bits),
            naive.map(f32::to_bits),
            "pixel {i}"
        );
    }
    println!(
        "{} pixels, bit for bit the naive interpreter's",
        image.len()
    );

    if let Some(out) = args.next() {
        let mut ppm = format!("P6 {SIZE} {SIZE} 255\n").into_bytes();
        ppm.extend(
            image
                .iter()
                .flat_map(|p| p[..3].iter().map(|c| (c * 255.0).round() as u8)),
        );
        std::fs::write(&out, ppm)?;
        println!("wrote {out}");
    }
    Ok(())
}
