//! Every file in `shaders/` parses and validates with naga, and agrees with the kernel table and the
//! Rust params structs, so a broken shader fails here and not at first dispatch.

use std::collections::BTreeSet;
use std::path::Path;

use manifold_core::kernels::{Access, Kernel, Shader};
use manifold_core::ops;
use naga::valid::{Capabilities, ValidationFlags, Validator};

fn shader_dir() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders"))
}

fn parse(file: &str, source: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = naga::front::wgsl::parse_str(source)
        .unwrap_or_else(|e| panic!("{file} does not parse:\n{}", e.emit_to_string(source)));
    // conv1d_lanes.wgsl broadcasts within a subgroup; only it may, and the device runs it only
    // where wgpu's SUBGROUP feature is present.
    let capabilities = if file == "conv1d_lanes.wgsl" { Capabilities::SUBGROUP } else { Capabilities::default() };
    let info = Validator::new(ValidationFlags::all(), capabilities)
        .subgroup_stages(naga::valid::ShaderStages::COMPUTE)
        .subgroup_operations(naga::valid::SubgroupOperationSet::all())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{file} does not validate:\n{}", e.emit_to_string(source)));
    (module, info)
}

#[test]
fn every_shader_file_parses_and_validates() {
    let mut on_disk = BTreeSet::new();
    for entry in std::fs::read_dir(shader_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "wgsl") {
            let file = path.file_name().unwrap().to_string_lossy().to_string();
            parse(&file, &std::fs::read_to_string(&path).unwrap());
            on_disk.insert(file);
        }
    }
    let known: BTreeSet<String> = Shader::ALL.iter().map(|s| s.file().to_string()).collect();
    assert_eq!(on_disk, known, "shaders/ and Shader::ALL must list the same files");
}

fn params_size(kernel: Kernel) -> usize {
    use Kernel::*;
    use std::mem::size_of;
    match kernel {
        Conv1dForward
        | Conv1dBackwardInput
        | Conv1dBackwardWeight
        | Conv1dBackwardBias
        | Conv1dForwardLanes
        | Conv1dBackwardInputLanes => size_of::<ops::conv1d::Params>(),
        MaxPoolForward | MaxPoolBackward => size_of::<ops::maxpool::Params>(),
        DepoolForward | DepoolBackward => size_of::<ops::depool::Params>(),
        ActivationForward | ActivationBackward => size_of::<ops::activation::Params>(),
        DropoutForward | DropoutBackward => size_of::<ops::dropout::Params>(),
        MseForward | MseBackward => size_of::<ops::mse::Params>(),
        L1Forward | L1Backward => size_of::<ops::l1::Params>(),
        ReduceSum => size_of::<ops::reduce::Params>(),
        AdamStep => size_of::<ops::adam::Params>(),
        GramForward | GramBackward => size_of::<ops::gram::Params>(),
        PackBlocks | PackFrames => size_of::<ops::pack::Params>(),
        FmaPeak => size_of::<ops::fma::Params>(),
        BiasForward | BiasBackward => size_of::<ops::bias::Params>(),
        ChannelMseForward | ChannelMseBackward => size_of::<ops::channel_mse::Params>(),
        InterleaveForward | InterleaveBackward => size_of::<ops::interleave::Params>(),
        FootSlidingForward | FootSlidingBackward => size_of::<ops::foot_sliding::Params>(),
        BoneLengthForward | BoneLengthBackward => size_of::<ops::bone_length::Params>(),
        PinForward | PinBackward => size_of::<ops::pin::Params>(),
        RootPathForward | RootPathBackward => size_of::<ops::root_path::Params>(),
    }
}

#[test]
fn kernel_table_matches_the_shaders() {
    for &kernel in Kernel::ALL {
        let shader = kernel.shader();
        let (module, info) = parse(shader.file(), shader.source());
        let index = module
            .entry_points
            .iter()
            .position(|e| e.name == kernel.entry())
            .unwrap_or_else(|| panic!("{kernel:?}: no entry point `{}` in {}", kernel.entry(), shader.file()));
        // The grid the ops compute assumes the table's workgroup size.
        assert_eq!(
            module.entry_points[index].workgroup_size,
            [kernel.workgroup_size(), 1, 1],
            "{kernel:?}: the WGSL workgroup size differs from the kernel table's"
        );
        // Every binding the entry point uses is in the table, so the pipeline layout covers it.
        let uses = info.get_entry_point(index);
        for (handle, global) in module.global_variables.iter() {
            if let Some(binding) = &global.binding {
                if !uses[handle].is_empty() {
                    assert!(
                        kernel.bindings().iter().any(|&(b, _)| b == binding.binding),
                        "{kernel:?} uses binding {} ({:?}) but the kernel table leaves it out",
                        binding.binding,
                        global.name
                    );
                }
            }
        }
        for &(binding, access) in kernel.bindings() {
            let (_, global) = module
                .global_variables
                .iter()
                .find(|(_, g)| g.binding.as_ref().is_some_and(|b| b.group == 0 && b.binding == binding))
                .unwrap_or_else(|| panic!("{kernel:?}: {} has no binding {binding}", shader.file()));
            let space_ok = match (access, global.space) {
                (Access::Uniform, naga::AddressSpace::Uniform) => true,
                (Access::Read, naga::AddressSpace::Storage { access }) => !access.contains(naga::StorageAccess::STORE),
                (Access::ReadWrite, naga::AddressSpace::Storage { access }) => {
                    access.contains(naga::StorageAccess::STORE)
                }
                _ => false,
            };
            assert!(space_ok, "{kernel:?}: binding {binding} is {:?} in WGSL, {access:?} in the table", global.space);
            if access == Access::Uniform {
                let size = module.types[global.ty].inner.size(module.to_ctx()) as usize;
                assert_eq!(
                    size,
                    params_size(kernel),
                    "{kernel:?}: WGSL Params is {size} bytes, the Rust struct differs"
                );
                assert_eq!(size % 16, 0, "{kernel:?}: Params must be padded to 16 bytes");
            }
        }
    }
}

/// conv1d's Rust side sizes the lanes kernels' grid and padding from the same frames tile the WGSL
/// loops over.
#[test]
fn the_lanes_tile_agrees_with_the_shader() {
    let (module, _) = parse(Shader::Conv1dLanes.file(), Shader::Conv1dLanes.source());
    let (_, tile) = module.constants.iter().find(|(_, c)| c.name.as_deref() == Some("TILE")).expect("a TILE constant");
    let value = match module.global_expressions[tile.init] {
        naga::Expression::Literal(naga::Literal::U32(v)) => v as usize,
        ref other => panic!("TILE is {other:?}, not a u32 literal"),
    };
    assert_eq!(value, ops::conv1d::LANE_TILE, "conv1d_lanes.wgsl's TILE and conv1d::LANE_TILE differ");
}
