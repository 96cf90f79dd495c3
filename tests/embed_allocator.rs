//! An embedder brings its own global allocator: the library must not declare one (two
//! `#[global_allocator]`s in one binary fail to link, so this test binary is the check).

#[global_allocator]
static EMBEDDER: std::alloc::System = std::alloc::System;

#[test]
fn the_library_links_under_the_embedders_allocator() {
    let program = texshade::compiler::front::parse_unchecked("shader s\n  constant1 0.5\nend\n")
        .expect("parses");
    let inputs = texshade::vm::ConstantInputs {
        textures: vec![],
        coord_sets: vec![],
        lights: vec![],
        color: [0.0; 4],
        params: vec![],
    };
    let colour = texshade::vm::run(&program, &inputs).expect("runs");
    assert_eq!(colour.0, [0.5; 4]);
}
