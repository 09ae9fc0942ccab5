// Scene pass: draw the scene through an undistorted pinhole with a margin (the distortion is
// applied afterwards by the remap pass), lit by a point light at the lens.

struct View {
    lens_from_world: mat4x4<f32>,
    // fx, fy, cx, cy of the intermediate image, framebuffer convention (pixel centres at +0.5).
    intrinsics: vec4<f32>,
    // width, height, near, far.
    size: vec4<f32>,
    // light power (W-like units), ambient, exposure, unused.
    light: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var marker_texture: texture_2d_array<f32>;
@group(0) @binding(2) var marker_sampler: sampler;
@group(0) @binding(3) var tissue_texture: texture_2d<f32>;
@group(0) @binding(4) var tissue_sampler: sampler;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) material: u32,
    @location(4) layer: u32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) lens_p: vec3<f32>,
    @location(1) lens_n: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) @interpolate(flat) material: u32,
    @location(4) @interpolate(flat) layer: u32,
    @location(5) world_p: vec3<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    let p = (view.lens_from_world * vec4<f32>(v.position, 1.0)).xyz;
    let n = (view.lens_from_world * vec4<f32>(v.normal, 0.0)).xyz;
    let w = view.size.x;
    let h = view.size.y;
    let near = view.size.z;
    let far = view.size.w;
    // Pixel (framebuffer) u = fx X/Z + cx; NDC x = 2u/w − 1, y = 1 − 2v/h; clip = NDC · Z.
    let u = view.intrinsics.x * p.x + view.intrinsics.z * p.z;
    let vv = view.intrinsics.y * p.y + view.intrinsics.w * p.z;
    var out: VertexOut;
    out.clip = vec4<f32>(2.0 * u / w - p.z, p.z - 2.0 * vv / h, (p.z - near) * far / (far - near), p.z);
    out.lens_p = p;
    out.lens_n = n;
    out.uv = v.uv;
    out.material = v.material;
    out.layer = v.layer;
    out.world_p = v.position;
    return out;
}

struct FragmentOut {
    @location(0) colour: vec4<f32>,
    @location(1) depth: f32,
};

// The marker label's texture coordinates, finite and within a label of the label's own (the
// fragment's are in [0, 1]; only the helper pixels of a 2×2 quad that reach past a triangle
// seen edge-on extrapolate far beyond, towards infinity where the plane meets the lens
// plane). The sampler's implicit derivatives come from these, so one quad's footprint stays
// bounded: with the raw ones, Mesa's lavapipe (22.3) spent 25 s in its anisotropic filter on
// one 250-px region of a closed-loop frame (frame 208 of the closed_loop bench's path); so
// bounded, ~20 ms.
fn label_uv(uv: vec2<f32>) -> vec2<f32> {
    return select(vec2<f32>(0.0), clamp(uv, vec2<f32>(-1.0), vec2<f32>(2.0)), uv == uv);
}

fn shade(in: VertexOut) -> vec4<f32> {
    if (in.material == 4u) {
        return vec4<f32>(1.0, 1.0, 1.0, 1.0);
    }
    var albedo = vec3<f32>(0.6, 0.6, 0.62);
    var specular = 0.5;
    var shininess = 40.0;
    switch in.material {
        case 0u: { albedo = vec3<f32>(0.42, 0.43, 0.45); specular = 0.35; shininess = 30.0; }
        case 1u: {
            let g = textureSample(marker_texture, marker_sampler, label_uv(in.uv), i32(in.layer)).r;
            // Printed ink on white label stock (satin: a weak, broad highlight).
            albedo = vec3<f32>(mix(0.05, 0.85, g));
            specular = 0.1;
            shininess = 20.0;
        }
        case 2u: {
            // Procedural tissue, precomputed on the CPU (see tissue.rs), tiled 16 times.
            albedo = textureSample(tissue_texture, tissue_sampler, in.uv * 16.0).rgb;
            specular = 0.35;
            shininess = 60.0;
        }
        case 3u: { albedo = vec3<f32>(0.06, 0.06, 0.07); specular = 0.12; shininess = 50.0; }
        case 5u: { albedo = vec3<f32>(0.35, 0.5, 0.15); specular = 0.4; shininess = 80.0; }
        default: {}
    }
    // Point light at the lens: inverse-square falloff; viewer and light coincide, so the
    // half vector is the light direction.
    let to_light = -in.lens_p;
    let d2 = max(dot(to_light, to_light), 1e-8);
    let l = to_light * inverseSqrt(d2);
    var n = normalize(in.lens_n);
    if (dot(n, l) < 0.0) { n = -n; }
    let ndl = max(dot(n, l), 0.0);
    let irradiance = view.light.x / d2;
    let radiance = albedo * (ndl * irradiance + view.light.y) + vec3<f32>(specular * pow(ndl, shininess) * irradiance);
    return vec4<f32>(radiance * view.light.z, 1.0);
}

// Colour and linear depth (for ground-truth visibility).
@fragment
fn fs_main(in: VertexOut) -> FragmentOut {
    var out: FragmentOut;
    out.colour = shade(in);
    out.depth = in.lens_p.z;
    return out;
}

// Colour only: the fast path when no ground truth is asked for.
@fragment
fn fs_colour(in: VertexOut) -> @location(0) vec4<f32> {
    return shade(in);
}

// Background: clears only the scissored region of interest (a full-screen triangle at the far
// plane), writing exactly what a clear of the whole target would.
@vertex
fn vs_background(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    return vec4<f32>(x, y, 1.0, 1.0);
}

const BACKGROUND: vec4<f32> = vec4<f32>(0.01, 0.005, 0.005, 1.0);

@fragment
fn fs_background() -> FragmentOut {
    var out: FragmentOut;
    out.colour = BACKGROUND;
    out.depth = bitcast<f32>(0x7f800000u);
    return out;
}

@fragment
fn fs_background_colour() -> @location(0) vec4<f32> {
    return BACKGROUND;
}
