// The sampler's main kernel: CCO membership (cco.wgsl) and grid step 0 of the thrust test
// (thrust.wgsl) of INVOCATION_SAMPLES velocity samples of one problem per invocation, in one dispatch.
// Prepended with types.wgsl, cco.wgsl and thrust.wgsl.

@compute @workgroup_size(WORKGROUP)
fn evaluate(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let s0 = invocation(gid, groups) * INVOCATION_SAMPLES;
    if (s0 >= params.n_samples) {
        return;
    }
    let p = sample_problem[s0];
    let pr = problems[p];
    cco(s0, pr);
    if (pr.samples.z != THRUST_NONE) {
        thrust_first(s0, p, pr);
    }
}
