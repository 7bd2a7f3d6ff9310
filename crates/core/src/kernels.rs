//! The kernel table: every compute entry point, the WGSL file it lives in, and its bindings.
//! This is the only place bind-group layouts are described.

/// An enum and its `ALL`, every variant in declaration order: the list is written by the macro,
/// so a new variant cannot be left out of it (and out of the checks that walk it).
macro_rules! table {
    ($(#[$meta:meta])* $vis:vis enum $name:ident { $($variant:ident,)* }) => {
        $(#[$meta])*
        $vis enum $name {
            $($variant,)*
        }

        impl $name {
            /// Every variant, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)*];
        }
    };
}

table! {
    /// One WGSL file in `shaders/`.
    #[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
    pub enum Shader {
        Conv1d,
        Conv1dLanes,
        MaxPool,
        Depool,
        Activation,
        Dropout,
        Mse,
        L1,
        Reduce,
        Adam,
        Gram,
        Pack,
        Fma,
        Bias,
        ChannelMse,
        Interleave,
        FootSliding,
        BoneLength,
        Pin,
        RootPath,
    }
}

impl Shader {
    /// File name under `shaders/`.
    pub fn file(self) -> &'static str {
        match self {
            Shader::Conv1d => "conv1d.wgsl",
            Shader::Conv1dLanes => "conv1d_lanes.wgsl",
            Shader::MaxPool => "maxpool.wgsl",
            Shader::Depool => "depool.wgsl",
            Shader::Activation => "activation.wgsl",
            Shader::Dropout => "dropout.wgsl",
            Shader::Mse => "mse.wgsl",
            Shader::L1 => "l1.wgsl",
            Shader::Reduce => "reduce.wgsl",
            Shader::Adam => "adam.wgsl",
            Shader::Gram => "gram.wgsl",
            Shader::Pack => "pack.wgsl",
            Shader::Fma => "fma.wgsl",
            Shader::Bias => "bias.wgsl",
            Shader::ChannelMse => "channel_mse.wgsl",
            Shader::Interleave => "interleave.wgsl",
            Shader::FootSliding => "foot_sliding.wgsl",
            Shader::BoneLength => "bone_length.wgsl",
            Shader::Pin => "pin.wgsl",
            Shader::RootPath => "root_path.wgsl",
        }
    }

    pub fn source(self) -> &'static str {
        match self {
            Shader::Conv1d => include_str!("../../../shaders/conv1d.wgsl"),
            Shader::Conv1dLanes => include_str!("../../../shaders/conv1d_lanes.wgsl"),
            Shader::MaxPool => include_str!("../../../shaders/maxpool.wgsl"),
            Shader::Depool => include_str!("../../../shaders/depool.wgsl"),
            Shader::Activation => include_str!("../../../shaders/activation.wgsl"),
            Shader::Dropout => include_str!("../../../shaders/dropout.wgsl"),
            Shader::Mse => include_str!("../../../shaders/mse.wgsl"),
            Shader::L1 => include_str!("../../../shaders/l1.wgsl"),
            Shader::Reduce => include_str!("../../../shaders/reduce.wgsl"),
            Shader::Adam => include_str!("../../../shaders/adam.wgsl"),
            Shader::Gram => include_str!("../../../shaders/gram.wgsl"),
            Shader::Pack => include_str!("../../../shaders/pack.wgsl"),
            Shader::Fma => include_str!("../../../shaders/fma.wgsl"),
            Shader::Bias => include_str!("../../../shaders/bias.wgsl"),
            Shader::ChannelMse => include_str!("../../../shaders/channel_mse.wgsl"),
            Shader::Interleave => include_str!("../../../shaders/interleave.wgsl"),
            Shader::FootSliding => include_str!("../../../shaders/foot_sliding.wgsl"),
            Shader::BoneLength => include_str!("../../../shaders/bone_length.wgsl"),
            Shader::Pin => include_str!("../../../shaders/pin.wgsl"),
            Shader::RootPath => include_str!("../../../shaders/root_path.wgsl"),
        }
    }
}

/// How a kernel uses one binding. Binding 0 of every kernel is its uniform params struct.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Access {
    Uniform,
    Read,
    ReadWrite,
}

use Access::{Read, ReadWrite, Uniform};

table! {
    /// One compute entry point.
    #[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
    pub enum Kernel {
        Conv1dForward,
        Conv1dBackwardInput,
        Conv1dBackwardWeight,
        Conv1dBackwardBias,
        Conv1dForwardLanes,
        Conv1dBackwardInputLanes,
        MaxPoolForward,
        MaxPoolBackward,
        DepoolForward,
        DepoolBackward,
        ActivationForward,
        ActivationBackward,
        DropoutForward,
        DropoutBackward,
        MseForward,
        MseBackward,
        L1Forward,
        L1Backward,
        ReduceSum,
        AdamStep,
        GramForward,
        GramBackward,
        PackBlocks,
        PackFrames,
        FmaPeak,
        BiasForward,
        BiasBackward,
        ChannelMseForward,
        ChannelMseBackward,
        InterleaveForward,
        InterleaveBackward,
        FootSlidingForward,
        FootSlidingBackward,
        BoneLengthForward,
        BoneLengthBackward,
        PinForward,
        PinBackward,
        RootPathForward,
        RootPathBackward,
    }
}

impl Kernel {
    /// Invocations per workgroup, as the entry point's `@workgroup_size` declares (all along x);
    /// the ops size their grids from it, and `tests/shaders.rs` holds the two together.
    pub const fn workgroup_size(self) -> u32 {
        match self {
            Kernel::ReduceSum => 1,
            Kernel::Conv1dForwardLanes | Kernel::Conv1dBackwardInputLanes => 8,
            _ => 64,
        }
    }

    pub fn shader(self) -> Shader {
        use Kernel::*;
        match self {
            Conv1dForward | Conv1dBackwardInput | Conv1dBackwardWeight | Conv1dBackwardBias => Shader::Conv1d,
            Conv1dForwardLanes | Conv1dBackwardInputLanes => Shader::Conv1dLanes,
            MaxPoolForward | MaxPoolBackward => Shader::MaxPool,
            DepoolForward | DepoolBackward => Shader::Depool,
            ActivationForward | ActivationBackward => Shader::Activation,
            DropoutForward | DropoutBackward => Shader::Dropout,
            MseForward | MseBackward => Shader::Mse,
            L1Forward | L1Backward => Shader::L1,
            ReduceSum => Shader::Reduce,
            AdamStep => Shader::Adam,
            GramForward | GramBackward => Shader::Gram,
            PackBlocks | PackFrames => Shader::Pack,
            FmaPeak => Shader::Fma,
            BiasForward | BiasBackward => Shader::Bias,
            ChannelMseForward | ChannelMseBackward => Shader::ChannelMse,
            InterleaveForward | InterleaveBackward => Shader::Interleave,
            FootSlidingForward | FootSlidingBackward => Shader::FootSliding,
            BoneLengthForward | BoneLengthBackward => Shader::BoneLength,
            PinForward | PinBackward => Shader::Pin,
            RootPathForward | RootPathBackward => Shader::RootPath,
        }
    }

    /// The WGSL entry point's name.
    pub fn entry(self) -> &'static str {
        use Kernel::*;
        match self {
            Conv1dForward | MaxPoolForward | DepoolForward | ActivationForward | DropoutForward | MseForward
            | L1Forward | GramForward | BiasForward | ChannelMseForward | InterleaveForward | FootSlidingForward
            | BoneLengthForward | PinForward | RootPathForward => "forward",
            Conv1dBackwardInput => "backward_input",
            Conv1dBackwardWeight => "backward_weight",
            Conv1dBackwardBias => "backward_bias",
            Conv1dForwardLanes => "forward_lanes",
            Conv1dBackwardInputLanes => "backward_input_lanes",
            MaxPoolBackward | DepoolBackward | ActivationBackward | DropoutBackward | MseBackward | L1Backward
            | GramBackward | BiasBackward | ChannelMseBackward | InterleaveBackward | FootSlidingBackward
            | BoneLengthBackward | PinBackward | RootPathBackward => "backward",
            ReduceSum => "sum",
            AdamStep => "step",
            PackBlocks => "blocks",
            PackFrames => "frames",
            FmaPeak => "peak",
        }
    }

    /// Bindings in the order a dispatch supplies its buffers, each with its WGSL binding number.
    /// Binding 0, the params uniform, comes first in every kernel.
    pub fn bindings(self) -> &'static [(u32, Access)] {
        use Kernel::*;
        match self {
            // params, padded src (x), blocked weight (rows of taps for lanes), bias, dst (y)
            Conv1dForward | Conv1dForwardLanes => &[(0, Uniform), (1, Read), (2, Read), (3, Read), (4, ReadWrite)],
            // params, padded src (dy), blocked transposed weight (rows of taps for lanes), dst (dx)
            Conv1dBackwardInput | Conv1dBackwardInputLanes => &[(0, Uniform), (1, Read), (2, Read), (4, ReadWrite)],
            // params, padded src (x), blocked dy, grad_weight
            Conv1dBackwardWeight => &[(0, Uniform), (1, Read), (2, Read), (6, ReadWrite)],
            // params, grad_out (dy), grad_bias
            Conv1dBackwardBias => &[(0, Uniform), (5, Read), (7, ReadWrite)],
            // params, x, y, argmax
            MaxPoolForward => &[(0, Uniform), (1, Read), (2, ReadWrite), (3, ReadWrite)],
            // params, dy, argmax, dx
            MaxPoolBackward => &[(0, Uniform), (4, Read), (5, Read), (6, ReadWrite)],
            // params, x, y
            DepoolForward | ActivationForward | DropoutForward => &[(0, Uniform), (1, Read), (2, ReadWrite)],
            // params, dy, dx
            DepoolBackward | DropoutBackward => &[(0, Uniform), (3, Read), (4, ReadWrite)],
            // params, x, dy, dx
            ActivationBackward => &[(0, Uniform), (1, Read), (3, Read), (4, ReadWrite)],
            // params, prediction, target, partials
            MseForward => &[(0, Uniform), (1, Read), (2, Read), (3, ReadWrite)],
            // params, prediction, target, grad
            MseBackward => &[(0, Uniform), (1, Read), (2, Read), (4, ReadWrite)],
            // params, x, partials
            L1Forward => &[(0, Uniform), (1, Read), (2, ReadWrite)],
            // params, x, grad (accumulated into)
            L1Backward => &[(0, Uniform), (1, Read), (3, ReadWrite)],
            // params, partials, out
            ReduceSum => &[(0, Uniform), (1, Read), (2, ReadWrite)],
            // params, param, grad, m, v
            AdamStep => &[(0, Uniform), (1, ReadWrite), (2, Read), (3, ReadWrite), (4, ReadWrite)],
            // params, h, g
            GramForward => &[(0, Uniform), (1, Read), (2, ReadWrite)],
            // params, h, dg, dh
            GramBackward => &[(0, Uniform), (1, Read), (3, Read), (4, ReadWrite)],
            // params, x, out
            PackBlocks | PackFrames => &[(0, Uniform), (1, Read), (2, ReadWrite)],
            // params, out
            FmaPeak => &[(0, Uniform), (1, ReadWrite)],
            // params, x (added to in place), b
            BiasForward => &[(0, Uniform), (1, ReadWrite), (2, Read)],
            // params, dy, db
            BiasBackward => &[(0, Uniform), (3, Read), (4, ReadWrite)],
            // params, x, target, partials, weights
            ChannelMseForward => &[(0, Uniform), (1, Read), (2, Read), (3, ReadWrite), (5, Read)],
            // params, x, target, dx, weights
            ChannelMseBackward => &[(0, Uniform), (1, Read), (2, Read), (4, ReadWrite), (5, Read)],
            // params, y, scale, offset, v
            InterleaveForward => &[(0, Uniform), (1, Read), (2, Read), (3, Read), (4, ReadWrite)],
            // params, scale, dv, dy
            InterleaveBackward => &[(0, Uniform), (2, Read), (5, Read), (6, ReadWrite)],
            // params, v, contacts, partials
            FootSlidingForward => &[(0, Uniform), (1, Read), (2, Read), (3, ReadWrite)],
            // params, v, contacts, dv
            FootSlidingBackward => &[(0, Uniform), (1, Read), (2, Read), (4, ReadWrite)],
            // params, v, bones, partials, reference, affine
            BoneLengthForward => &[(0, Uniform), (1, Read), (2, Read), (3, ReadWrite), (5, Read), (6, Read)],
            // params, v, bones, dv, reference, affine
            BoneLengthBackward => &[(0, Uniform), (1, Read), (2, Read), (4, ReadWrite), (5, Read), (6, Read)],
            // params, v, pins, path, partials
            PinForward => &[(0, Uniform), (1, Read), (2, Read), (3, Read), (4, ReadWrite)],
            // params, v, pins, path, dv, dpath
            PinBackward => &[(0, Uniform), (1, Read), (2, Read), (3, Read), (5, ReadWrite), (6, ReadWrite)],
            // params, v, path
            RootPathForward => &[(0, Uniform), (1, Read), (2, ReadWrite)],
            // params, v, path, dpath, dv
            RootPathBackward => &[(0, Uniform), (1, Read), (3, Read), (4, Read), (5, ReadWrite)],
        }
    }
}
