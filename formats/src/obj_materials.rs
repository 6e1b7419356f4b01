//! An OBJ's MTL materials as glTF materials: the diffuse colour, and the texture maps glTF has a
//! place for. `map_Kd` becomes the base colour texture; `norm` (and a `bump`/`map_Bump` whose
//! image is a colour image, as exporters write normal maps) the normal texture, with `-bm` as
//! its scale; a grayscale bump map is a height map, not a normal map, and is left out with a
//! warning, as is every map glTF's core material has no place for. Images are named by their
//! uri; the writer embeds the ones it can read from the input's folder.

use crate::error::{Error, Result};
use crate::gltf::percent_encode as percent_encode_name;
use crate::resolve_inside;
use serde_json::{json, Value};
use std::io::Read;
use std::path::Path;

/// An MTL map statement's value: its options (`-bm 0.5`, ...) and then the file name (which may
/// hold spaces).
#[derive(Debug, PartialEq)]
struct MapStatement {
    file: String,
    bump_multiplier: Option<f32>,
}

/// The number of arguments each MTL map option takes (`-o`, `-s`, `-t` take 1 to 3 numbers).
fn option_arguments(option: &str) -> Option<(usize, usize)> {
    Some(match option {
        "-blendu" | "-blendv" | "-cc" | "-clamp" | "-texres" | "-imfchan" | "-type" | "-boost"
        | "-bm" => (1, 1),
        "-mm" => (2, 2),
        "-o" | "-s" | "-t" => (1, 3),
        _ => return None,
    })
}

fn parse_map(value: &str) -> Option<MapStatement> {
    let words: Vec<&str> = value.split_whitespace().collect();
    let mut k = 0;
    let mut bump_multiplier = None;
    while k < words.len() {
        let Some((least, most)) = option_arguments(words[k]) else {
            break;
        };
        let option = words[k];
        k += 1;
        let mut taken = 0;
        while taken < most && k < words.len() {
            let numeric = words[k].parse::<f32>().is_ok();
            if taken >= least && !numeric {
                break;
            }
            if option == "-bm" {
                bump_multiplier = words[k].parse().ok();
            }
            k += 1;
            taken += 1;
        }
    }
    let file = words[k..].join(" ");
    (!file.is_empty()).then_some(MapStatement {
        file,
        bump_multiplier,
    })
}

/// Whether the image file starts as a grayscale image: PNG colour type 0 or 4, or a JPEG
/// frame of one component. `None` when it cannot be read or is another format.
fn grayscale(file: &Path) -> Option<bool> {
    let mut head = [0u8; 4096];
    let read = std::fs::File::open(file).ok()?.read(&mut head).ok()?;
    let head = &head[..read];
    if head.starts_with(b"\x89PNG\r\n\x1a\n") && head.len() > 25 {
        return Some(matches!(head[25], 0 | 4));
    }
    if head.starts_with(&[0xFF, 0xD8]) {
        // The first start-of-frame marker (SOF0..SOF15 but DHT, JPG, DAC) names the components.
        let mut at = 2;
        while at + 9 < head.len() && head[at] == 0xFF {
            let marker = head[at + 1];
            let length = u16::from_be_bytes([head[at + 2], head[at + 3]]) as usize;
            if (0xC0..=0xCF).contains(&marker) && !matches!(marker, 0xC4 | 0xC8 | 0xCC) {
                return Some(head[at + 9] == 1);
            }
            at += 2 + length;
        }
    }
    None
}

/// The glTF materials, images and textures of `materials`, and a warning per map left out.
/// `folder` is the OBJ's, where the maps are looked for.
pub(crate) struct GltfMaterials {
    pub(crate) materials: Vec<Value>,
    pub(crate) images: Vec<Value>,
    pub(crate) textures: Vec<Value>,
    /// For each material, whether it got a normal texture.
    pub(crate) normal_mapped: Vec<bool>,
}

pub(crate) fn gltf_materials(
    path: &Path,
    folder: &Path,
    materials: &[tobj::Material],
    warnings: &mut Vec<String>,
) -> Result<GltfMaterials> {
    let mut out = GltfMaterials {
        materials: Vec::new(),
        images: Vec::new(),
        textures: Vec::new(),
        normal_mapped: Vec::new(),
    };
    let texture_of = |out: &mut GltfMaterials, file: &str| -> usize {
        let uri = percent_encode_name(file);
        match out
            .images
            .iter()
            .position(|image| image["uri"] == uri.as_str())
        {
            Some(image) => image,
            None => {
                out.images.push(json!({ "uri": uri }));
                out.textures.push(json!({ "source": out.images.len() - 1 }));
                out.images.len() - 1
            }
        }
    };
    for m in materials {
        let name = crate::name_for_message(&m.name);
        let diffuse = m.diffuse.unwrap_or([1.0, 1.0, 1.0]);
        if let Some(bad) = diffuse.iter().find(|v| !v.is_finite()) {
            return Err(Error::format(
                path,
                format!("material '{name}': Kd {bad} is not a finite colour"),
            ));
        }
        // glTF's baseColorFactor is in [0, 1]; MTL files carry HDR-ish values now and then.
        let [r, g, b] = diffuse.map(|v| v.clamp(0.0, 1.0));
        if [r, g, b] != diffuse {
            warnings.push(format!(
                "material '{name}': Kd {diffuse:?} clamped to [0, 1]"
            ));
        }
        let mut material = json!({
            "name": m.name,
            "pbrMetallicRoughness": { "baseColorFactor": [r, g, b, 1.0], "metallicFactor": 0.0 }
        });
        if let Some(map) = m.diffuse_texture.as_deref().and_then(parse_map) {
            let texture = texture_of(&mut out, &map.file);
            material["pbrMetallicRoughness"]["baseColorTexture"] = json!({ "index": texture });
        }
        let norm = m.unknown_param.get("norm").and_then(|v| parse_map(v));
        let bump = m.normal_texture.as_deref().and_then(parse_map);
        let normal = match (norm, bump) {
            (Some(norm), _) => Some(norm),
            (None, Some(bump)) => {
                let file = resolve_inside(folder, &bump.file, path, "bump map").ok();
                if file.as_deref().and_then(grayscale) == Some(true) {
                    warnings.push(format!(
                        "material '{name}': bump map '{}' is a grayscale height map, not a normal map; not carried over",
                        crate::name_for_message(&bump.file)
                    ));
                    None
                } else {
                    Some(bump)
                }
            }
            (None, None) => None,
        };
        out.normal_mapped.push(normal.is_some());
        if let Some(map) = normal {
            let texture = texture_of(&mut out, &map.file);
            let mut info = json!({ "index": texture });
            if let Some(scale) = map.bump_multiplier.filter(|s| s.is_finite()) {
                info["scale"] = scale.into();
            }
            material["normalTexture"] = info;
        }
        let mut left_out: Vec<&str> = [
            ("map_Ka", m.ambient_texture.is_some()),
            ("map_Ks", m.specular_texture.is_some()),
            ("map_Ns", m.shininess_texture.is_some()),
            ("map_d", m.dissolve_texture.is_some()),
        ]
        .into_iter()
        .filter_map(|(map, present)| present.then_some(map))
        .collect();
        left_out.extend(
            [
                "disp",
                "decal",
                "refl",
                "map_Pr",
                "map_Pm",
                "map_Ke",
                "map_Ps",
                "map_aniso",
            ]
            .into_iter()
            .filter(|key| m.unknown_param.contains_key(*key)),
        );
        if !left_out.is_empty() {
            warnings.push(format!(
                "material '{name}': {} not carried over (no place in glTF's core material)",
                left_out.join(", ")
            ));
        }
        out.materials.push(material);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_options_are_skipped_and_the_bump_multiplier_kept() {
        let parsed = |v: &str| parse_map(v).map(|m| (m.file, m.bump_multiplier));
        assert_eq!(parsed("normal.png"), Some(("normal.png".into(), None)));
        assert_eq!(parsed("-bm 0.5 n.png"), Some(("n.png".into(), Some(0.5))));
        assert_eq!(
            parsed("-o 0.1 0.2 -s 2 -clamp on my texture.png"),
            Some(("my texture.png".into(), None))
        );
        assert_eq!(
            parsed("-mm 0 1 -bm 2 -o 1 x.jpg"),
            Some(("x.jpg".into(), Some(2.0)))
        );
        assert_eq!(parsed("-bm 0.5"), None);
    }
}
