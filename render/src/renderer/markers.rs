//! The marker textures of a scene, uploaded as a texture array when the set of markers changes.

use super::*;

impl StereoRenderer {
    /// Upload the textures of the scene's markers when the set changed.
    pub(super) fn prepare_markers(&mut self, scene: &Scene) -> Result<(), RenderError> {
        let mut ids: Vec<u32> = scene.markers.iter().map(|m| m.id).collect();
        ids.sort_unstable();
        ids.dedup();
        if ids.is_empty() {
            ids.push(0);
        }
        if self.markers.as_ref().is_some_and(|m| m.ids == ids) {
            return Ok(());
        }
        let elements = self.catalog.element_set();
        let mut images = Vec::new();
        let mut map = None;
        for &id in &ids {
            let design = self.catalog.marker(id)?;
            let (img, m) = render_texture(&elements, &design, self.settings.marker_px_per_mm)?;
            images.push(img);
            map = Some(m);
        }
        let map = map.expect("at least one marker");
        let (w, h) = (map.width_px, map.height_px);
        let mips = 32 - w.max(h).leading_zeros();
        let tex = texture(
            &self.gpu,
            "markers",
            w,
            h,
            wgpu::TextureFormat::R8Unorm,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            mips,
            ids.len() as u32,
        );
        for (layer, img) in images.iter().enumerate() {
            let mut level = img.clone();
            for mip in 0..mips {
                let (lw, lh) = level.dimensions();
                self.gpu.queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &tex,
                        mip_level: mip,
                        origin: wgpu::Origin3d {
                            x: 0,
                            y: 0,
                            z: layer as u32,
                        },
                        aspect: wgpu::TextureAspect::All,
                    },
                    level.as_raw(),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(lw),
                        rows_per_image: Some(lh),
                    },
                    wgpu::Extent3d {
                        width: lw,
                        height: lh,
                        depth_or_array_layers: 1,
                    },
                );
                // Box-filtered next level (mipmaps for distant markers).
                let (nw, nh) = ((lw / 2).max(1), (lh / 2).max(1));
                level =
                    image::imageops::resize(&level, nw, nh, image::imageops::FilterType::Triangle);
            }
        }
        self.marker_uploads += 1;
        self.markers = Some(MarkerTextures {
            ids,
            texture: tex,
            map,
        });
        Ok(())
    }
}
