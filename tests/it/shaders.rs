//! Every WGSL kernel parses and validates with naga (no GPU needed), and the WGSL structs have
//! the sizes of their Rust mirrors in `compute::layout`.

use ccoguide::compute::KERNELS;
use ccoguide::compute::layout::LAYOUTS;

#[test]
fn every_kernel_parses_and_validates() {
    for (name, entry, src) in KERNELS {
        let module = naga::front::wgsl::parse_str(src)
            .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
        let mut v = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        );
        v.validate(&module)
            .unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert!(
            module.entry_points.iter().any(|e| e.name == entry),
            "{name} has entry point {entry}"
        );
    }
}

#[test]
fn wgsl_struct_sizes_match_the_rust_layouts() {
    for (name, _, src) in KERNELS {
        let module = naga::front::wgsl::parse_str(src).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).unwrap();
        for (wgsl, size) in LAYOUTS {
            let (handle, _) = module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(wgsl))
                .unwrap_or_else(|| panic!("{name} declares {wgsl}"));
            assert_eq!(
                layouter[handle].size as usize, size,
                "{name}: size of {wgsl}"
            );
        }
    }
}

#[test]
fn wgsl_member_offsets_match_the_rust_layouts() {
    use ccoguide::compute::layout::{GpuParams, ObstacleRow, PredRow, ProblemRow, RotorRow};
    use std::mem::offset_of;
    let expected: [(&str, Vec<(&str, usize)>); 5] = [
        (
            "Params",
            vec![
                ("n_samples", offset_of!(GpuParams, n_samples)),
                ("n_problems", offset_of!(GpuParams, n_problems)),
                ("capacity", offset_of!(GpuParams, capacity)),
                ("groups", offset_of!(GpuParams, groups)),
                ("cache_steps", offset_of!(GpuParams, cache_steps)),
                ("cco_rows", offset_of!(GpuParams, cco_rows)),
                ("unused_1", offset_of!(GpuParams, unused_1)),
                ("unused_2", offset_of!(GpuParams, unused_2)),
            ],
        ),
        (
            "ProblemRow",
            vec![
                ("counts", offset_of!(ProblemRow, counts)),
                ("bases", offset_of!(ProblemRow, bases)),
                ("samples", offset_of!(ProblemRow, samples)),
                ("consts", offset_of!(ProblemRow, consts)),
                ("inertia", offset_of!(ProblemRow, inertia)),
                ("early", offset_of!(ProblemRow, early)),
                ("cco", offset_of!(ProblemRow, cco)),
            ],
        ),
        (
            "ObstacleRow",
            vec![
                ("offset_radius", offset_of!(ObstacleRow, offset_radius)),
                ("slope", offset_of!(ObstacleRow, slope)),
            ],
        ),
        (
            "PredRow",
            vec![
                ("accel", offset_of!(PredRow, accel)),
                ("jerk", offset_of!(PredRow, jerk)),
                ("snap", offset_of!(PredRow, snap)),
            ],
        ),
        (
            "RotorRow",
            vec![
                ("alloc", offset_of!(RotorRow, alloc)),
                ("bounds", offset_of!(RotorRow, bounds)),
            ],
        ),
    ];
    let module = naga::front::wgsl::parse_str(KERNELS[1].2).unwrap();
    for (wgsl, fields) in expected {
        let ty = module
            .types
            .iter()
            .find(|(_, t)| t.name.as_deref() == Some(wgsl))
            .unwrap()
            .1;
        let naga::TypeInner::Struct { members, .. } = &ty.inner else {
            panic!("{wgsl} is a struct")
        };
        assert_eq!(members.len(), fields.len(), "{wgsl} member count");
        for (m, (name, off)) in members.iter().zip(fields) {
            assert_eq!(m.name.as_deref(), Some(name), "{wgsl} member order");
            assert_eq!(m.offset as usize, off, "{wgsl}.{name} offset");
        }
    }
}

#[test]
fn wgsl_constants_match_the_rust_ones() {
    // The constants both sides index with: a mismatch would shift every result.
    use ccoguide::compute::SAMPLER_WGSL;
    use ccoguide::compute::layout::{
        CACHE_STEPS, HEADING_UNPACKED, INVOCATION_SAMPLES, MAX_ROTORS, NONE, PLAN_ENTRY, PLAN_LIST,
        RESULTS_HEAD, STATE_WORDS, THRUST_IMPOSSIBLE, THRUST_NONE, THRUST_TEST,
    };
    let module = naga::front::wgsl::parse_str(SAMPLER_WGSL).unwrap();
    let value = |name: &str| -> u64 {
        let (_, c) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("the sampler declares {name}"));
        match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(v)) => u64::from(v),
            ref e => panic!("{name} = {e:?}"),
        }
    };
    assert_eq!(value("RESULTS_HEAD"), RESULTS_HEAD);
    assert_eq!(value("INVOCATION_SAMPLES"), INVOCATION_SAMPLES as u64);
    assert_eq!(value("MAX_ROTORS"), MAX_ROTORS as u64);
    assert_eq!(value("NONE"), u64::from(NONE));
    assert_eq!(value("HEADING_UNPACKED"), u64::from(HEADING_UNPACKED));
    assert_eq!(value("STATE_WORDS"), STATE_WORDS as u64);
    assert_eq!(value("PLAN_LIST"), PLAN_LIST as u64);
    assert_eq!(value("PLAN_ENTRY"), PLAN_ENTRY as u64);
    assert_eq!(value("CACHE_STEPS"), CACHE_STEPS as u64);
    assert_eq!(value("THRUST_NONE"), u64::from(THRUST_NONE));
    assert_eq!(value("THRUST_TEST"), u64::from(THRUST_TEST));
    assert_eq!(value("THRUST_IMPOSSIBLE"), u64::from(THRUST_IMPOSSIBLE));
}

#[test]
fn the_early_exit_state_words_match_the_rust_layout() {
    // The host reads each problem's state back as an `EarlyState`: its fields sit at the
    // word indices the kernels write (ST_* in shaders/early.wgsl).
    use ccoguide::compute::SAMPLER_WGSL;
    use ccoguide::compute::layout::EarlyState;
    use std::mem::offset_of;
    let module = naga::front::wgsl::parse_str(SAMPLER_WGSL).unwrap();
    let word = |name: &str| -> usize {
        let (_, c) = module
            .constants
            .iter()
            .find(|(_, c)| c.name.as_deref() == Some(name))
            .unwrap_or_else(|| panic!("the sampler declares {name}"));
        match module.global_expressions[c.init] {
            naga::Expression::Literal(naga::Literal::U32(v)) => 4 * v as usize,
            ref e => panic!("{name} = {e:?}"),
        }
    };
    assert_eq!(word("ST_BEST1"), offset_of!(EarlyState, best1));
    assert_eq!(word("ST_BEST2"), offset_of!(EarlyState, best2));
    assert_eq!(word("ST_PAIRS"), offset_of!(EarlyState, pairs));
    assert_eq!(word("ST_STEPS"), offset_of!(EarlyState, steps));
    assert_eq!(word("ST_HEAD1"), offset_of!(EarlyState, head1));
    assert_eq!(word("ST_HEAD2"), offset_of!(EarlyState, head2));
}
