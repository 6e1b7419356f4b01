//! The normal maps `tbn preview` draws with: each primitive's own normal texture (its image,
//! texture coordinates with KHR_texture_transform, and scale), decoded and packed side by side
//! into the one image the renderer samples; a primitive whose map cannot be had is drawn with
//! the procedural bump, with a warning that says why.

use tbn::gpu::preview::{Image, Vertex};
use tbn_formats::{Scene, ScenePrimitive};

/// How one primitive's normal map is drawn.
pub(crate) struct PrimitiveMap {
    /// Its rectangle of [`NormalMaps::image`] (x, y, width, height in [0, 1]).
    region: [f32; 4],
    /// Per mesh vertex: where the map is sampled (transformed, glTF's v-down).
    texcoords: Vec<[f32; 2]>,
    /// `normalTexture.scale`.
    scale: f32,
}

/// Every drawn primitive's normal map.
pub(crate) struct NormalMaps {
    /// The decoded maps, side by side (`None` when no primitive has one).
    pub(crate) image: Option<Image>,
    /// Per drawn slot (see [`NormalMaps::read`]), `None` for the procedural bump.
    pub(crate) maps: Vec<Option<PrimitiveMap>>,
}

impl NormalMaps {
    /// Reads and decodes the normal map of each of `slots` (a processed primitive of `scene`,
    /// and the mesh and primitive index whose material is drawn with its results: its own or
    /// a copy's) for a device whose images reach `most_side` pixels a side. A map shared by
    /// several slots is decoded once. One map is drawn at its own size (at most
    /// [`PREVIEW_MAP_SIDE`]); several share that side in a grid of equal cells.
    pub(crate) fn read(
        scene: &Scene,
        slots: &[(&ScenePrimitive, (usize, usize))],
        most_side: u32,
    ) -> NormalMaps {
        let mut images: Vec<Vec<u8>> = Vec::new();
        let mut wanted = Vec::new();
        for &(primitive, slot) in slots {
            let Some(texture) = tbn_formats::normal_texture(scene, primitive, slot) else {
                wanted.push(None);
                continue;
            };
            let fallback = |why: String| {
                warn(primitive, &why);
                None
            };
            let entry = match (texture.bytes, texture.texcoords) {
                (Err(why), _) => fallback(why),
                (_, None) => fallback(format!(
                    "its normal texture reads TEXCOORD_{}, which it lacks",
                    texture.tex_coord
                )),
                (Ok(bytes), Some(texcoords)) => {
                    let image = images.iter().position(|b| *b == bytes).unwrap_or_else(|| {
                        images.push(bytes);
                        images.len() - 1
                    });
                    Some((image, texcoords, texture.scale))
                }
            };
            wanted.push(entry);
        }
        let side = PREVIEW_MAP_SIDE.min(most_side as u64) as u32;
        let (image, places) = match images.as_slice() {
            [] => (None, Vec::new()),
            [only] => match decode_normal_map(only, side) {
                Some(map) => (Some(map), vec![Some([0.0, 0.0, 1.0, 1.0])]),
                None => (None, vec![None]),
            },
            _ => pack(&images, side),
        };
        let maps = slots
            .iter()
            .zip(wanted)
            .map(|(&(primitive, _), entry)| {
                let (image, texcoords, scale) = entry?;
                let Some(region) = places[image] else {
                    warn(
                        primitive,
                        "its normal map is not a PNG or JPEG tbn can decode",
                    );
                    return None;
                };
                Some(PrimitiveMap {
                    region,
                    texcoords,
                    scale,
                })
            })
            .collect();
        NormalMaps { image, maps }
    }

    /// How many primitives are drawn with their own map, and how many with the procedural bump.
    pub(crate) fn counts(&self) -> (usize, usize) {
        let own = self.maps.iter().flatten().count();
        (own, self.maps.len() - own)
    }
}

/// Sets `vertices` (preview vertices drawn for slot `k`, one per output vertex, whose mesh
/// vertices are `source`) to sample the slot's map.
pub(crate) fn apply(maps: &NormalMaps, k: usize, vertices: &mut [Vertex], source: &[u32]) {
    let Some(Some(map)) = maps.maps.get(k) else {
        return;
    };
    for (vertex, &s) in vertices.iter_mut().zip(source) {
        vertex.map_uv = map.texcoords[s as usize];
        vertex.map_region = map.region;
        vertex.map_scale = [map.scale, 0.0];
    }
}

fn warn(primitive: &ScenePrimitive, why: &str) {
    eprintln!(
        "tbn: warning: {}: {why}; drawn with the procedural bump",
        primitive.label
    );
}

/// Decodes `images` one at a time into a grid of equal square cells within `side` pixels a
/// side, each resampled (nearest texel) to its cell: the packed image (`None` when none
/// decodes or the grid does not fit in memory) and each image's rectangle (`None` where it
/// does not decode).
fn pack(images: &[Vec<u8>], side: u32) -> (Option<Image>, Vec<Option<[f32; 4]>>) {
    let count = images.len() as u32;
    let columns = (count as f64).sqrt().ceil() as u32;
    let rows = count.div_ceil(columns);
    let cell = side / columns;
    let (width, height) = (columns * cell, rows * cell);
    let bytes = (width * height * 4) as usize;
    if let Err(error) = tbn::ensure_memory(bytes, "the normal maps") {
        eprintln!("tbn: warning: {error}; the procedural bump is drawn instead");
        return (None, vec![None; images.len()]);
    }
    let mut rgba = vec![0u8; bytes];
    let mut places = Vec::with_capacity(images.len());
    for (k, encoded) in images.iter().enumerate() {
        let Some(map) = decode_normal_map(encoded, side) else {
            places.push(None);
            continue;
        };
        let (x0, y0) = ((k as u32 % columns) * cell, (k as u32 / columns) * cell);
        for y in 0..cell {
            let sy = (y as u64 * map.height as u64 / cell as u64) as usize;
            for x in 0..cell {
                let sx = (x as u64 * map.width as u64 / cell as u64) as usize;
                let from = (sy * map.width as usize + sx) * 4;
                let to = (((y0 + y) * width + x0 + x) * 4) as usize;
                rgba[to..to + 4].copy_from_slice(&map.rgba[from..from + 4]);
            }
        }
        places.push(Some([
            x0 as f32 / width as f32,
            y0 as f32 / height as f32,
            cell as f32 / width as f32,
            cell as f32 / height as f32,
        ]));
    }
    if places.iter().all(Option::is_none) {
        return (None, places);
    }
    eprintln!(
        "tbn: warning: {} normal maps are drawn at {cell}x{cell} each for the preview",
        places.iter().flatten().count()
    );
    let image = Image {
        width,
        height,
        rgba,
    };
    (Some(image), places)
}

/// The longest side of the normal map the preview samples: larger PNG maps are decoded at an
/// integer fraction of their size (every k-th pixel of every k-th row, row by row, so a huge
/// map never takes its full size in memory), larger JPEG maps are left out with a warning.
const PREVIEW_MAP_SIDE: u64 = 4096;

/// Decodes a PNG or JPEG normal map to RGBA8 of at most `side` pixels a side (other formats,
/// or a map that cannot be had: `None`, with a warning where the reason is not the format).
fn decode_normal_map(bytes: &[u8], side: u32) -> Option<Image> {
    let side = side as u64;
    if bytes.starts_with(&[0xFF, 0xD8]) {
        return decode_jpeg(bytes, side as usize);
    }
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().ok()?;
    // The header's size is the file's word: a 200-byte PNG may declare 100000 x 100000 pixels,
    // so nothing is allocated for it beyond one row and the decimated map.
    let (width, height) = (reader.info().width as u64, reader.info().height as u64);
    let step = width.max(height).div_ceil(side).max(1);
    if step > 1 && reader.info().interlaced {
        eprintln!(
            "tbn: warning: the normal map is an interlaced {width}x{height} PNG, over {side} pixels a side; not used"
        );
        return None;
    }
    let (out_width, out_height) = (width.div_ceil(step), height.div_ceil(step));
    let (color, _) = reader.output_color_type();
    let channels = match color {
        png::ColorType::Rgba => 4,
        png::ColorType::Rgb => 3,
        _ => return None,
    };
    let size = (out_width * out_height * 4) as usize;
    if let Err(error) = tbn::ensure_memory(size.saturating_mul(2), "the normal map") {
        eprintln!("tbn: warning: {error}; not used");
        return None;
    }
    let mut rgba = Vec::with_capacity(size);
    let mut y = 0u64;
    while let Ok(Some(row)) = reader.next_row() {
        if y % step == 0 {
            for pixel in row.data().chunks_exact(channels).step_by(step as usize) {
                rgba.extend_from_slice(&pixel[..3]);
                rgba.push(if channels == 4 { pixel[3] } else { 255 });
            }
        }
        y += 1;
    }
    if rgba.len() != size {
        eprintln!(
            "tbn: warning: the {width}x{height} PNG normal map is truncated or corrupt; not used"
        );
        return None;
    }
    if step > 1 {
        eprintln!(
            "tbn: warning: the {width}x{height} normal map is sampled at {out_width}x{out_height} for the preview"
        );
    }
    Some(Image {
        width: out_width as u32,
        height: out_height as u32,
        rgba,
    })
}

/// Decodes a JPEG normal map of at most `side` pixels a side to RGBA8 (zune-jpeg), within the
/// memory check; a larger one is left out with a warning.
fn decode_jpeg(bytes: &[u8], side: usize) -> Option<Image> {
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGBA)
        .set_max_width(side)
        .set_max_height(side);
    let mut decoder =
        zune_jpeg::JpegDecoder::new_with_options(std::io::Cursor::new(bytes), options);
    if let Err(error) = decoder.decode_headers() {
        eprintln!("tbn: warning: the JPEG normal map cannot be read ({error}); not used");
        return None;
    }
    let info = decoder.info()?;
    let size = decoder.output_buffer_size()?;
    if let Err(error) = tbn::ensure_memory(size.saturating_mul(2), "the normal map") {
        eprintln!("tbn: warning: {error}; not used");
        return None;
    }
    let rgba = decoder
        .decode()
        .map_err(|error| {
            eprintln!("tbn: warning: the JPEG normal map cannot be decoded ({error}); not used")
        })
        .ok()?;
    Some(Image {
        width: info.width as u32,
        height: info.height as u32,
        rgba,
    })
}
