// The D435i colour camera: a pinhole in the OpenCV optical frame (x right, y down, z forward),
// projected in the vertex shader; colour plus camera z (for the depth image) out.

struct Light {
    dir: vec4<f32>,       // world direction the light travels, w = 1 if used
    diffuse: vec4<f32>,
    specular: vec4<f32>,
};

struct Camera {
    world_to_cam: mat4x4<f32>,
    cam_to_world: mat4x4<f32>,
    intrinsics: vec4<f32>,  // fx, fy, cx, cy
    viewport: vec4<f32>,    // width, height, near, far
    origin: vec4<f32>,      // the view's left column in the targets
    ambient: vec4<f32>,
    sky_top: vec4<f32>,
    sky_bottom: vec4<f32>,
    lights: array<Light, 4>,
};

struct Geom {
    model: mat4x4<f32>,
    color: vec4<f32>,
    material: vec4<f32>,    // specular, shininess, textured (0/1), NIR reflectivity / visible grey
    uv_scale: vec4<f32>,    // texrepeat u, v
};

// The camera is a storage buffer, not a uniform one: lavapipe compiles a variant of a shader for
// every new set of uniform-buffer values it finds in branches and stores (Mesa's inline-uniforms
// pass), so a pose in a uniform buffer meant one JIT compile per frame on any new view.
@group(0) @binding(0) var<storage, read> cam: Camera;
@group(0) @binding(1) var<storage, read> geoms: array<Geom>;
@group(1) @binding(0) var tex: texture_2d<f32>;
@group(1) @binding(1) var tex_sampler: sampler;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    // Lighting is per vertex (Gouraud): the lights are directional, so flat faces are exact,
    // and on a CPU rasteriser per-pixel lighting would cost half the frame.
    @location(0) diffuse: vec3<f32>,
    @location(1) specular: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) z_cam: f32,
    @location(4) @interpolate(flat) geom: u32,
    // |cos| between the surface normal and the line of sight: the emitter's incidence (it sits
    // beside the imager), for the IR images.
    @location(5) facing: f32,
};

fn project(p_cam: vec3<f32>) -> vec4<f32> {
    let k = cam.intrinsics;
    let w = cam.viewport.x;
    let h = cam.viewport.y;
    let near = cam.viewport.z;
    let far = cam.viewport.w;
    // Pixel centres sit at integer OpenCV coordinates: window x = u + 0.5.
    let x = (k.x * p_cam.x + (k.z + 0.5) * p_cam.z) * 2.0 / w - p_cam.z;
    let y = p_cam.z - (k.y * p_cam.y + (k.w + 0.5) * p_cam.z) * 2.0 / h;
    let z = (p_cam.z - near) * far / (far - near);
    return vec4<f32>(x, y, z, p_cam.z);
}

@vertex
fn vs_geom(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>, @location(2) uv: vec2<f32>,
           @builtin(instance_index) geom: u32) -> VertexOut {
    let g = geoms[geom];
    let world = (g.model * vec4<f32>(pos, 1.0)).xyz;
    let p_cam = (cam.world_to_cam * vec4<f32>(world, 1.0)).xyz;
    let eye = cam.cam_to_world[3].xyz;
    let view = normalize(eye - world);
    var n = normalize((g.model * vec4<f32>(normal, 0.0)).xyz);
    if (dot(n, view) < 0.0) {
        n = -n; // two-sided: planes and thin discs are seen from both sides
    }
    var diffuse = cam.ambient.rgb;
    var specular = vec3<f32>(0.0);
    for (var i = 0u; i < 4u; i = i + 1u) {
        let light = cam.lights[i];
        if (light.dir.w > 0.5) {
            let l = -normalize(light.dir.xyz);
            let d = max(dot(n, l), 0.0);
            let h = normalize(l + view);
            diffuse = diffuse + light.diffuse.rgb * d;
            specular = specular + light.specular.rgb * pow(max(dot(n, h), 0.0), max(g.material.y * 128.0, 1.0)) * g.material.x * f32(d > 0.0);
        }
    }
    var out: VertexOut;
    out.clip = project(p_cam);
    out.diffuse = diffuse;
    out.specular = specular;
    out.uv = uv * g.uv_scale.xy;
    out.z_cam = p_cam.z;
    out.geom = geom;
    out.facing = dot(n, view);
    return out;
}

struct FragOut {
    @location(0) color: vec4<f32>,
    @location(1) z: u32,
};

// The surface's colour: its geom's or material's, times its texture.
fn base_color(in: VertexOut) -> vec4<f32> {
    let g = geoms[in.geom];
    if (g.material.z > 0.5) {
        return g.color * textureSample(tex, tex_sampler, in.uv);
    }
    return g.color;
}

@fragment
fn fs_geom(in: VertexOut) -> FragOut {
    let base = base_color(in);
    let rgb = base.rgb * in.diffuse + in.specular;
    var out: FragOut;
    out.color = vec4<f32>(clamp(rgb, vec3<f32>(0.0), vec3<f32>(1.0)), base.a);
    out.z = bitcast<u32>(in.z_cam);
    return out;
}

// The D435i's IR imagers: what the CPU needs to form the IR image with the emitter's dots cast
// on it. r: the scene's light as the colour camera sees it (grey), g: the surface's albedo
// (grey), both scaled to the NIR reflectivity, b: the emitter's incidence; z as for colour.
@fragment
fn fs_ir(in: VertexOut) -> FragOut {
    let g = geoms[in.geom];
    let base = base_color(in);
    let grey = vec3<f32>(0.299, 0.587, 0.114);
    let lit = clamp(dot(base.rgb * in.diffuse, grey) * g.material.w, 0.0, 1.0);
    var out: FragOut;
    out.color = vec4<f32>(lit, clamp(dot(base.rgb, grey) * g.material.w, 0.0, 1.0), in.facing, base.a);
    out.z = bitcast<u32>(in.z_cam);
    return out;
}

// The sky: a full-screen triangle behind everything, shaded by the elevation of each pixel's ray.
struct SkyOut {
    @builtin(position) clip: vec4<f32>,
};

@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> SkyOut {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
    var out: SkyOut;
    out.clip = vec4<f32>(xy, 1.0, 1.0);
    return out;
}

@fragment
fn fs_sky(in: SkyOut) -> FragOut {
    let k = cam.intrinsics;
    let u = in.clip.x - 0.5 - cam.origin.x;
    let v = in.clip.y - 0.5;
    let ray = (cam.cam_to_world * vec4<f32>((u - k.z) / k.x, (v - k.w) / k.y, 1.0, 0.0)).xyz;
    let up = clamp(normalize(ray).z * 0.5 + 0.5, 0.0, 1.0);
    var out: FragOut;
    out.color = vec4<f32>(mix(cam.sky_bottom.rgb, cam.sky_top.rgb, up), 1.0);
    out.z = 0u;
    return out;
}
