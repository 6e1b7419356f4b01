//! The contract between the Rust side and the shaders, written once: the numbers both sides use
//! (windows, scan chunk, input flags, binding numbers, info words, mikktspace's face flags and
//! ids, the final pass's modes and tangent format codes) and the push constants' layout are
//! taken from the Rust definitions and generated into `shaders/generated/` (`constants.glsl`,
//! which the shaders include, and `params.glsl`, the passes' push constants). A test regenerates it and
//! fails on any difference (`TBN_BLESS=1` writes it), as `tests/shaders.rs` does for the SPIR-V.

use super::bindings::{Binding, FLAG_INDICES_U16, FLAG_UV_V_DOWN, PARAMS_FIELDS};
use super::final_vertices::{format_code, mode};
use super::info::{word, INFO_WORDS};
use super::vulkan::{CHUNK, PARTS};
use crate::mikktspace::{
    DEGENERATE, FALLBACK, GROUP_ID, GROUP_WITH_ANY, NO_NEIGHBOR, PRESERVING, W_NEGATIVE,
};
use crate::packing::TangentFormat;

/// How a number is written in GLSL.
#[derive(Clone, Copy)]
enum Literal {
    /// `3`
    Int,
    /// `256u`
    Uint,
    /// `0x3FFFFFFFu`
    Hex,
}

/// One `#define`: name, value, how it is written, what it is.
struct Define(&'static str, u64, Literal, &'static str);

fn defines() -> Vec<Define> {
    use Literal::*;
    let binding = |b: Binding| b as u64;
    vec![
        Define(
            "PARTS",
            PARTS as u64,
            Int,
            "windows per binding (`gpu::vulkan::PARTS`)",
        ),
        Define(
            "CHUNK",
            CHUNK,
            Uint,
            "words per scan chunk (`gpu::vulkan::CHUNK`)",
        ),
        Define(
            "FLAG_UV_V_DOWN",
            FLAG_UV_V_DOWN as u64,
            Uint,
            "INPUT_FLAGS: uvs as glTF stores them, tbn reads 1 - v",
        ),
        Define(
            "FLAG_INDICES_U16",
            FLAG_INDICES_U16 as u64,
            Uint,
            "INPUT_FLAGS: two 16-bit indices per word, the first in the low half",
        ),
        Define(
            "INDEX_IN",
            binding(Binding::IndexIn),
            Uint,
            "bindings (`gpu::bindings::Binding`)",
        ),
        Define("POSITION_IN", binding(Binding::PositionIn), Uint, ""),
        Define("UV_IN", binding(Binding::UvIn), Uint, ""),
        Define("NORMAL_IN", binding(Binding::NormalIn), Uint, ""),
        Define("VERTEX_SCRATCH", binding(Binding::VertexScratch), Uint, ""),
        Define("FACE_SCRATCH", binding(Binding::FaceScratch), Uint, ""),
        Define("TANGENT_OUT", binding(Binding::TangentOut), Uint, ""),
        Define("INDEX_OUT", binding(Binding::IndexOut), Uint, ""),
        Define("INFO_OUT", binding(Binding::InfoOut), Uint, ""),
        Define(
            "INFO_SPLITS",
            word::SPLITS as u64,
            Uint,
            "info words (`gpu::info`)",
        ),
        Define("INFO_FALLBACKS", word::FALLBACKS as u64, Uint, ""),
        Define("INFO_DEGENERATE", word::DEGENERATE as u64, Uint, ""),
        Define("INFO_MIRRORED", word::MIRRORED as u64, Uint, ""),
        Define(
            "INFO_PROBLEMS",
            word::BAD_INDEX as u64,
            Uint,
            "four problem reports of two words: indices, positions, uvs, normals",
        ),
        Define(
            "INFO_REMAP",
            INFO_WORDS as u64,
            Uint,
            "then the source of each split vertex",
        ),
        Define(
            "INFO_WORDS",
            INFO_WORDS as u64,
            Uint,
            "header words (`gpu::INFO_WORDS`)",
        ),
        Define(
            "PRESERVING",
            PRESERVING as u64,
            Uint,
            "mikktspace face flags (`mikktspace::faces`)",
        ),
        Define("GROUP_WITH_ANY", GROUP_WITH_ANY as u64, Uint, ""),
        Define("DEGENERATE", DEGENERATE as u64, Uint, ""),
        Define(
            "NO_NEIGHBOR",
            NO_NEIGHBOR as u64,
            Hex,
            "mikktspace ids and their high bits",
        ),
        Define("GROUP_ID", GROUP_ID as u64, Hex, ""),
        Define("W_NEGATIVE", W_NEGATIVE as u64, Hex, ""),
        Define("FALLBACK", FALLBACK as u64, Hex, ""),
        Define(
            "FINAL_COPY",
            mode::COPY as u64,
            Uint,
            "what a final-vertices dispatch writes (`gpu::final_vertices::mode`)",
        ),
        Define("FINAL_TANGENTS", mode::TANGENTS as u64, Uint, ""),
        Define("FINAL_NORMALS", mode::NORMALS as u64, Uint, ""),
        Define(
            "TANGENT_FORMAT_FLOAT",
            format_code(TangentFormat::Float) as u64,
            Uint,
            "stored tangent formats (`gpu::final_vertices::format_code`)",
        ),
        Define(
            "TANGENT_FORMAT_SNORM16",
            format_code(TangentFormat::Snorm16) as u64,
            Uint,
            "",
        ),
        Define(
            "TANGENT_FORMAT_SNORM8",
            format_code(TangentFormat::Snorm8) as u64,
            Uint,
            "",
        ),
        Define(
            "TANGENT_FORMAT_OCTAHEDRAL16",
            format_code(TangentFormat::Octahedral16) as u64,
            Uint,
            "",
        ),
        Define(
            "TANGENT_FORMAT_QTANGENT16",
            format_code(TangentFormat::QTangent16) as u64,
            Uint,
            "",
        ),
    ]
}

/// The first lines of each generated file.
const HEADER: &str =
    "// Generated from the Rust definitions by `gpu::contract` (src/gpu/contract.rs): do not\n\
                      // edit. `TBN_BLESS=1 cargo test -p tbn --lib contract` writes it.\n\n";

/// The generated files: `shaders/generated/constants.glsl` (every shader's numbers) and
/// `shaders/generated/params.glsl` (the passes' push constants).
pub(crate) fn glsl() -> [(&'static str, String); 2] {
    [("constants.glsl", constants()), ("params.glsl", params())]
}

fn constants() -> String {
    let mut text = String::from(HEADER);
    for Define(name, value, literal, doc) in defines() {
        if !doc.is_empty() {
            text.push_str(&format!("// {doc}\n"));
        }
        let value = match literal {
            Literal::Int => format!("{value}"),
            Literal::Uint => format!("{value}u"),
            Literal::Hex => format!("0x{value:08X}u"),
        };
        text.push_str(&format!("#define {name} {value}\n"));
    }
    text
}

fn params() -> String {
    let mut text = String::from(HEADER);
    text.push_str(
        "// Push constants (`gpu::bindings::Params`), offsets and strides in words.\n\
         layout(push_constant) uniform Params {\n",
    );
    for (name, words, doc) in PARAMS_FIELDS {
        let field = match words {
            1 => format!("    uint {name};"),
            n => format!("    uint {name}[{n}];"),
        };
        text.push_str(&format!("{field:<26}// {doc}\n"));
    }
    text.push_str("} params;\n");
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_generated_glsl_contract_is_the_committed_one() {
        let folder = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders/generated");
        for (name, generated) in glsl() {
            let path = folder.join(name);
            if std::env::var("TBN_BLESS").is_ok_and(|v| v == "1") {
                std::fs::create_dir_all(&folder).unwrap();
                std::fs::write(&path, &generated).unwrap();
            }
            let committed = std::fs::read_to_string(&path).unwrap_or_default();
            assert!(
                committed == generated,
                "{} differs from the Rust definitions; run TBN_BLESS=1 cargo test -p tbn --lib contract, then shaders/build.sh",
                path.display()
            );
        }
    }

    #[test]
    fn the_push_constant_table_is_the_struct() {
        let words: usize = PARAMS_FIELDS.iter().map(|(_, n, _)| n).sum();
        assert_eq!(
            4 * words,
            std::mem::size_of::<super::super::bindings::Params>()
        );
    }
}
