//! Headless previews: renders a mesh with its tangents in a 2 x 2 grid of views (lit with the
//! normal map, tangents as colours, w as colour, split and fallback vertices marked) with a
//! Vulkan graphics pipeline, and returns the pixels. Owns every object it creates for the
//! render and destroys them before returning.

mod objects;
mod pipeline;

use super::Context;
use crate::error::{Error, Result};
use ash::vk;
use glam::{Mat4, Vec3};
use objects::Objects;
use pipeline::Frame;

/// One vertex as the preview's vertex stage reads it (`shaders/preview_vertex.vert`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    /// Position.
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// glTF tangent (xyz, w).
    pub tangent: [f32; 4],
    /// Texture coordinates, v-up.
    pub uv: [f32; 2],
    /// 1 where the vertex is split at a seam (x) or has the fallback tangent (y), else 0.
    pub marker: [f32; 2],
    /// Where the normal map is sampled: the texture coordinates of its set with its transform
    /// applied (glTF's v-down), repeating over `map_region`.
    pub map_uv: [f32; 2],
    /// The vertex's normal map as a rectangle of [`PreviewRequest::normal_map`] (x, y, width,
    /// height, in [0, 1]); a zero width draws the procedural bump instead.
    pub map_region: [f32; 4],
    /// The normal texture's scale (x), the factor on the sampled normal's x and y; y unused.
    pub map_scale: [f32; 2],
}

/// Push constants of both preview stages.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct Push {
    view_projection: [f32; 16],
    light: [f32; 4],
    mode: [u32; 4],
}

/// An RGBA8 image (rows top to bottom).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub rgba: Vec<u8>,
}

/// What to render and how.
#[derive(Debug, Clone)]
pub struct PreviewRequest<'a> {
    /// The vertices.
    pub vertices: &'a [Vertex],
    /// Three per triangle.
    pub indices: &'a [u32],
    /// The normal maps (tangent space, glTF convention), side by side in one image that each
    /// vertex samples in its [`Vertex::map_region`].
    pub normal_map: Option<&'a Image>,
    /// Size of the whole grid; each view is a quarter.
    pub width: u32,
    /// Size of the whole grid; each view is a quarter.
    pub height: u32,
    /// Camera angle around the vertical axis, degrees.
    pub yaw_degrees: f32,
    /// Camera angle above the horizon, degrees.
    pub pitch_degrees: f32,
}

/// The camera framing the bounds of `vertices` from (yaw, pitch), for a view of `aspect`.
fn camera(vertices: &[Vertex], yaw: f32, pitch: f32, aspect: f32) -> (Mat4, Vec3) {
    let (mut low, mut high) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for v in vertices {
        low = low.min(Vec3::from(v.position));
        high = high.max(Vec3::from(v.position));
    }
    let centre = (low + high) * 0.5;
    let radius = ((high - low).length() * 0.5).max(1e-6);
    let (yaw, pitch) = (yaw.to_radians(), pitch.to_radians());
    let direction = Vec3::new(
        pitch.cos() * yaw.sin(),
        pitch.sin(),
        pitch.cos() * yaw.cos(),
    );
    let fov = 35f32.to_radians();
    let distance = radius / (fov * 0.5).sin() * 1.05;
    let eye = centre + direction * distance;
    let up = if direction.y.abs() > 0.99 {
        Vec3::Z
    } else {
        Vec3::Y
    };
    let view = Mat4::look_at_rh(eye, centre, up);
    let mut projection = Mat4::perspective_rh(
        fov,
        aspect,
        (distance - radius).max(distance * 1e-3),
        distance + radius,
    );
    projection.y_axis.y = -projection.y_axis.y; // Vulkan's y points down
    let light = (direction + up * 0.6 + view.inverse().x_axis.truncate() * -0.4).normalize();
    (projection * view, light)
}

/// Renders the 2 x 2 grid (top left: lit with the normal map; top right: tangents as colours;
/// bottom left: w; bottom right: split and fallback vertices) on `context`'s device, which
/// needs a graphics queue ([`super::ContextOptions::graphics`]).
pub fn render(context: &Context, request: &PreviewRequest) -> Result<Image> {
    let (width, height) = (request.width.max(2), request.height.max(2));
    if request.vertices.is_empty() || request.indices.is_empty() {
        return Err(Error::Usage("preview: nothing to draw".into()));
    }
    // Every image this makes, against the device's limit (the Vulkan usage would be invalid).
    let most = context.info().max_image_dimension_2d;
    let map = request.normal_map.map_or((1, 1), |m| (m.width, m.height));
    for (what, (w, h)) in [("the preview", (width, height)), ("the normal map", map)] {
        if w > most || h > most {
            return Err(Error::InvalidArgument(format!(
                "{what} is {w}x{h}, past this device's {most} pixels per side (maxImageDimension2D)"
            )));
        }
    }
    let d = context.device();
    let mut o = Objects {
        device: d,
        buffers: Vec::new(),
        images: Vec::new(),
        sampler: vk::Sampler::null(),
        render_pass: vk::RenderPass::null(),
        framebuffer: vk::Framebuffer::null(),
        set_layout: vk::DescriptorSetLayout::null(),
        pipeline_layout: vk::PipelineLayout::null(),
        pipeline: vk::Pipeline::null(),
        descriptor_pool: vk::DescriptorPool::null(),
        command_pool: vk::CommandPool::null(),
        fence: vk::Fence::null(),
    };
    let extent = vk::Extent2D { width, height };
    let colour_format = vk::Format::R8G8B8A8_UNORM;
    let depth_format = vk::Format::D32_SFLOAT;
    let (colour, colour_view) = o.image(
        context,
        colour_format,
        extent,
        vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
        vk::ImageAspectFlags::COLOR,
    )?;
    let (_, depth_view) = o.image(
        context,
        depth_format,
        extent,
        vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
        vk::ImageAspectFlags::DEPTH,
    )?;
    let flat = Image {
        width: 1,
        height: 1,
        rgba: vec![128, 128, 255, 255],
    };
    let map = request.normal_map.unwrap_or(&flat);
    let map_extent = vk::Extent2D {
        width: map.width,
        height: map.height,
    };
    let (texture, texture_view) = o.image(
        context,
        vk::Format::R8G8B8A8_UNORM,
        map_extent,
        vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST,
        vk::ImageAspectFlags::COLOR,
    )?;
    let (texels, _) = o.host_buffer(context, vk::BufferUsageFlags::TRANSFER_SRC, &map.rgba, 0)?;
    let (vertex_buffer, _) = o.host_buffer(
        context,
        vk::BufferUsageFlags::VERTEX_BUFFER,
        bytemuck::cast_slice(request.vertices),
        0,
    )?;
    let (index_buffer, _) = o.host_buffer(
        context,
        vk::BufferUsageFlags::INDEX_BUFFER,
        bytemuck::cast_slice(request.indices),
        0,
    )?;
    let pixel_bytes = width as u64 * height as u64 * 4;
    let (readback, readback_mapped) = o.host_buffer(
        context,
        vk::BufferUsageFlags::TRANSFER_DST,
        &[],
        pixel_bytes,
    )?;

    o.create_pass_and_layouts(
        (colour_format, depth_format),
        [colour_view, depth_view],
        extent,
    )?;
    o.create_pipeline()?;
    let (set, command_buffer) = o.create_set_and_commands(context, texture_view)?;
    o.draw(
        context,
        request,
        &Frame {
            command_buffer,
            set,
            texture,
            texels,
            map_extent,
            colour,
            extent,
            readback,
            vertex_buffer,
            index_buffer,
        },
    )?;
    let mut rgba = vec![0u8; pixel_bytes as usize];
    // SAFETY: the fence has signalled and the barrier made the copy host-visible; the mapping
    // holds `pixel_bytes` bytes.
    unsafe { std::ptr::copy_nonoverlapping(readback_mapped, rgba.as_mut_ptr(), rgba.len()) };
    Ok(Image {
        width,
        height,
        rgba,
    })
}

/// The preview vertices of one computed mesh: every output vertex with its source's position,
/// unit normal and UV, its tangent, and markers for split vertices (their source has more than
/// one output vertex) and fallback tangents ([`crate::Tangents::fallback`]), drawn with the
/// procedural bump (no `map_region`).
pub fn vertices(mesh: &crate::Mesh, tangents: &crate::Tangents) -> Vec<Vertex> {
    let adjacency = crate::mesh::Adjacency::build(&mesh.indices, mesh.vertex_count());
    let normals = crate::normals::unit_normals_over(mesh, &adjacency);
    let mut copies = vec![0u32; mesh.vertex_count()];
    for &s in &tangents.source {
        copies[s as usize] += 1;
    }
    tangents
        .tangents
        .iter()
        .zip(&tangents.source)
        .enumerate()
        .map(|(o, (t, &s))| {
            let s = s as usize;
            let fallback = tangents.fallback.get(o).copied().unwrap_or(false);
            Vertex {
                position: mesh.positions[s],
                normal: normals[s],
                tangent: *t,
                uv: mesh.uvs[s],
                marker: [
                    f32::from(u8::from(copies[s] > 1)),
                    f32::from(u8::from(fallback)),
                ],
                ..Vertex::default()
            }
        })
        .collect()
}
