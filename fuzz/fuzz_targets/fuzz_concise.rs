//! The concise parser on arbitrary text: it returns a program or diagnostics, never
//! panics, and a program it returns prints as text that parses back to the same text.
#![no_main]

use libfuzzer_sys::fuzz_target;
use texshade_compiler::front::{concise, render};

fuzz_target!(|data: &[u8]| {
    let src = String::from_utf8_lossy(data);
    match concise::parse(&src) {
        Ok(program) => {
            let text = program.to_string();
            let again = concise::parse(&text).expect("the Display form of a parsed program parses");
            assert_eq!(again.to_string(), text, "Display round trip");
        }
        Err(diags) => {
            let _ = render(&diags, "fuzz.tsh", &src);
        }
    }
});
