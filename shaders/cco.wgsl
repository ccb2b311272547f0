// CCO membership and first flagged interval per velocity sample (paper eqs 59-63 with the
// soundness bound of src/guidance/cco.rs). CPU twin: CcoTables::time_to_collision.
// Prepended with types.wgsl.

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> velocity: array<vec4<f32>>;      // (v, |v|)
@group(0) @binding(2) var<storage, read> grid: array<vec4<f32>>;          // (g0, g1, 0, 0) per k
@group(0) @binding(3) var<storage, read> obstacles: array<ObstacleRow>;   // i * n_steps + k
@group(0) @binding(4) var<storage, read> obstacle_start: array<u32>;      // per obstacle
@group(0) @binding(5) var<storage, read_write> first_interval: array<u32>; // per sample, NONE: outside

@compute @workgroup_size(64)
fn cco(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s = gid.y * groups.x * 64u + gid.x;
    if (s >= params.n_velocity) {
        return;
    }
    let v = velocity[s];
    var first = params.n_steps;
    for (var i = 0u; i < params.n_obstacles; i = i + 1u) {
        let start = obstacle_start[i];
        if (start >= first) {
            continue;
        }
        let base = i * params.n_steps;
        let g_prev = grid[start - 1u];
        let row_prev = obstacles[base + start - 1u];
        let p_prev = g_prev.x * v.xyz + row_prev.offset_radius.xyz;
        var d2_prev = dot(p_prev, p_prev);
        var rad_prev = row_prev.offset_radius.w;
        for (var k = start; k < first; k = k + 1u) {
            let g = grid[k];
            let row = obstacles[base + k];
            let p = g.x * v.xyz + row.offset_radius.xyz;
            let d2 = dot(p, p);
            let rad = row.offset_radius.w;
            let reach = (row.slope.x + g.y * v.w) * params.step;
            let far_prev = rad_prev + reach;
            let far = rad + reach;
            if (!(d2_prev > far_prev * far_prev && d2 > far * far)) {
                let m_prev = sqrt(d2_prev) - rad_prev;
                let m = sqrt(d2) - rad;
                if (0.5 * (m_prev + m) - 0.5 * reach <= 0.0) {
                    first = k;
                    break;
                }
            }
            d2_prev = d2;
            rad_prev = rad;
        }
    }
    first_interval[s] = select(NONE, first, first < params.n_steps);
}
