//! Small stages for the unit tests of the passes below the scalar IR.

use texshade_vm::{Input, ParamId, ScalarOp, Shift, TexId};

use super::{Operand, ScalarNode, ScalarStage, StageInput};

/// A texture input reading all four components.
pub fn tex(t: u16) -> StageInput {
    StageInput {
        input: Input::Texture {
            tex: TexId(t),
            set: 0,
        },
        coords: None,
        used: 0b1111,
        is_depth: false,
    }
}

/// A node of `op` on `args` (the unused ones repeat the first).
pub fn node(op: ScalarOp, args: &[Operand], shift: Option<i32>) -> ScalarNode {
    let a0 = args[0];
    ScalarNode {
        op,
        args: [a0, *args.get(1).unwrap_or(&a0), *args.get(2).unwrap_or(&a0)],
        shift: shift.map(|s| Shift::new(s).expect("a shift in range")),
    }
}

pub fn inp(input: u16, comp: u8) -> Operand {
    Operand::Input { input, comp }
}

pub fn param(p: u16, comp: u8) -> Operand {
    Operand::Param {
        param: ParamId(p),
        comp,
    }
}

/// Per component `(in0 * in1 + c0) * param 0`, one result: four independent chains
/// sharing a constant and a param.
pub fn blend() -> ScalarStage {
    let mut s = ScalarStage {
        name: "blend".into(),
        inputs: vec![tex(0), tex(1)],
        consts: vec![0.5],
        ..ScalarStage::default()
    };
    let mut result = [None; 4];
    for c in 0..4u8 {
        s.nodes.push(node(
            ScalarOp::Mad,
            &[inp(0, c), inp(1, c), Operand::Const(0)],
            Some(0),
        ));
        let m = Operand::Node(s.nodes.len() as u32 - 1);
        s.nodes
            .push(node(ScalarOp::Mul, &[m, param(0, c)], Some(0)));
        result[c as usize] = Some(Operand::Node(s.nodes.len() as u32 - 1));
    }
    s.results = vec![result];
    s
}
