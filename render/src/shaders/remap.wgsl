// Remap pass: for every output pixel of the (region of the) distorted image, look up where it
// falls in the undistorted intermediate image (a table computed on the CPU with the
// controller's camera model), filter, and apply the sensor: blur, vignetting, noise, gamma.

struct Remap {
    // Output region origin in full-frame pixels, full-frame size.
    roi: vec4<f32>,
    // supersampling scale, defocus radius (output px), motion blur dx, dy (output px).
    taps: vec4<f32>,
    // read noise σ, shot noise gain, vignetting strength, gamma.
    sensor: vec4<f32>,
    // principal point (full frame px), half diagonal (px), unused.
    optics: vec4<f32>,
    // seed (two words), lens index, unused.
    seed: vec4<u32>,
    // origin of the intermediate image held (its box in the whole intermediate image; 0 when
    // the whole image is held), unused, unused.
    source: vec4<f32>,
};

@group(0) @binding(0) var<uniform> params: Remap;
@group(0) @binding(1) var lut: texture_2d<f32>;
@group(0) @binding(2) var source: texture_2d<f32>;
@group(0) @binding(3) var source_sampler: sampler;

@vertex
fn vs_main(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    return vec4<f32>(x, y, 0.0, 1.0);
}

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn uniform01(a: u32) -> f32 {
    return (f32(a >> 8u) + 0.5) / 16777216.0;
}

fn sample_at(q: vec2<f32>) -> vec3<f32> {
    let size = vec2<f32>(textureDimensions(source));
    let s = params.taps.x;
    var acc = vec3<f32>(0.0);
    let n = i32(s);
    for (var j = 0; j < n; j = j + 1) {
        for (var i = 0; i < n; i = i + 1) {
            let o = vec2<f32>(f32(i) + 0.5, f32(j) + 0.5) - 0.5 * s;
            acc = acc + textureSampleLevel(source, source_sampler, (q + o) / size, 0.0).rgb;
        }
    }
    return acc / (s * s);
}

/// The sensor's encoded colour of output pixel `frag` (of the region).
fn sensor_colour(frag: vec4<f32>) -> vec3<f32> {
    let pixel = vec2<i32>(frag.xy) + vec2<i32>(params.roi.xy);
    let q = textureLoad(lut, pixel, 0).xy - params.source.xy;
    let s = params.taps.x;
    var colour = vec3<f32>(0.0);
    let defocus = params.taps.y;
    let motion = params.taps.zw;
    if (defocus > 0.0 || dot(motion, motion) > 0.0) {
        // Eight taps: on a disc of the defocus radius, spread evenly along the motion vector
        // (the exposure sweeps the path uniformly); a pure defocus also keeps the centre tap.
        var acc = vec3<f32>(0.0);
        for (var k = 0; k < 8; k = k + 1) {
            let a = 6.2831853 * (f32(k) + 0.5) / 8.0;
            let t = (f32(k) + 0.5) / 8.0 - 0.5;
            let o = (vec2<f32>(cos(a), sin(a)) * defocus * 0.7 + motion * t) * s;
            acc = acc + sample_at(q + o);
        }
        if (dot(motion, motion) > 0.0) {
            colour = acc / 8.0;
        } else {
            colour = (acc + sample_at(q)) / 9.0;
        }
    } else {
        colour = sample_at(q);
    }
    // Vignetting: cos⁴-like fall-off with the distance from the principal point.
    let r = length(vec2<f32>(pixel) - params.optics.xy) / params.optics.z;
    let gain = 1.0 / pow(1.0 + params.sensor.z * r * r, 2.0);
    colour = clamp(colour * gain, vec3<f32>(0.0), vec3<f32>(1.0));
    // Sensor noise: Gaussian read noise plus shot noise, seeded per pixel and channel.
    if (params.sensor.x > 0.0 || params.sensor.y > 0.0) {
        let base = pcg(u32(pixel.x) * 1973u + u32(pixel.y) * 9277u + params.seed.x * 26699u + params.seed.y * 7919u + params.seed.z * 104729u);
        var noisy = vec3<f32>(0.0);
        for (var c = 0u; c < 3u; c = c + 1u) {
            let h1 = pcg(base + c * 2u + 1u);
            let h2 = pcg(h1 ^ 0x9e3779b9u);
            let g = sqrt(-2.0 * log(uniform01(h1))) * cos(6.2831853 * uniform01(h2));
            let sigma = sqrt(params.sensor.x * params.sensor.x + params.sensor.y * colour[c]);
            noisy[c] = colour[c] + sigma * g;
        }
        colour = clamp(noisy, vec3<f32>(0.0), vec3<f32>(1.0));
    }
    return pow(colour, vec3<f32>(1.0 / params.sensor.w));
}

@fragment
fn fs_main(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    return vec4<f32>(sensor_colour(frag), 1.0);
}

// Grey output (what the tracker reads): Rec. 601 luma of the encoded colour, as a colour
// camera's driver would convert it.
@fragment
fn fs_grey(@builtin(position) frag: vec4<f32>) -> @location(0) vec4<f32> {
    let c = sensor_colour(frag);
    return vec4<f32>(dot(c, vec3<f32>(0.299, 0.587, 0.114)), 0.0, 0.0, 1.0);
}
