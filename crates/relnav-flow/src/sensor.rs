//! A camera with correlation flow as a flow sensor: frames in, rows of
//! `relnav flow`'s output (and of the log's `flow.csv`) out.

use nalgebra::Vector3;

use super::velocity::{CameraMount, GyroTrack};
use super::{CorrelationFlow, FlowConfig, FlowError, FlowSample, Frame};

/// The peak-to-sidelobe ratio above which a shift is valid: the threshold
/// the paper's data use. Texture-less or blurred-out frames fall below it.
pub const PSR_VALID: f64 = 40.0;

/// Columns of a [`FlowRow`], in order (`flow.csv` of the log format, docs/log-format.md).
pub const FLOW_OUTPUT_COLUMNS: [&str; 7] = [
    "t", "shift_x", "shift_y", "psr", "flow_x", "flow_y", "quality",
];

/// Columns appended when rotation and scale are estimated.
pub const ROTATION_SCALE_COLUMNS: [&str; 5] =
    ["rotation", "scale", "rs_psr", "yaw_rate", "vz_over_h"];

/// Rotation and scale of a row, with the rates they give.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotationScaleRow {
    /// Content rotation from the previous frame, rad (image +x towards +y).
    pub rotation: f64,
    /// Content magnification from the previous frame.
    pub scale: f64,
    /// Peak-to-sidelobe ratio of the log-polar correlator.
    pub psr: f64,
    /// Body rate about body z, rad/s.
    pub yaw_rate: f64,
    /// Body z velocity over the height, 1/s (> 0 climbing).
    pub vz_over_h: f64,
}

/// One output row: a frame matched against the previous one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowRow {
    /// Middle of the frame interval, s ([`FlowSample::mid_time`]).
    pub t: f64,
    /// Content displacement from the previous frame, px, `[x right, y down]`.
    pub shift: [f64; 2],
    /// Peak-to-sidelobe ratio of the translation correlator.
    pub psr: f64,
    /// The log format's flow: body velocity over ground / height, 1/s,
    /// `[body x, body y]`.
    pub flow_b: [f64; 2],
    /// Whether the gyroscope's rotation was removed from `flow_b`.
    pub derotated: bool,
    /// Rotation and scale, when estimated.
    pub rotation_scale: Option<RotationScaleRow>,
}

impl FlowRow {
    /// Quality for `flow.csv`: the peak-to-sidelobe ratio.
    pub fn quality(&self) -> f64 {
        self.psr
    }

    /// The row in the columns of [`FLOW_OUTPUT_COLUMNS`], then those of
    /// [`ROTATION_SCALE_COLUMNS`] when rotation and scale are estimated.
    pub fn values(&self) -> Vec<f64> {
        let mut values = vec![
            self.t,
            self.shift[0],
            self.shift[1],
            self.psr,
            self.flow_b[0],
            self.flow_b[1],
            self.quality(),
        ];
        if let Some(rs) = &self.rotation_scale {
            values.extend([rs.rotation, rs.scale, rs.psr, rs.yaw_rate, rs.vz_over_h]);
        }
        values
    }

    /// The row of the log's `flow.csv`: `t, flow_x, flow_y, quality`.
    pub fn log_row(&self) -> [f64; 4] {
        [self.t, self.flow_b[0], self.flow_b[1], self.quality()]
    }
}

/// Correlation flow, the camera's mounting and optionally the gyroscope.
pub struct FlowSensor {
    flow: CorrelationFlow,
    mount: CameraMount,
    gyro: Option<GyroTrack>,
}

impl FlowSensor {
    /// A sensor for `image_width × image_height` frames. With `gyro`, every
    /// row whose frame interval the gyro covers is de-rotated.
    pub fn new(
        config: &FlowConfig,
        mount: CameraMount,
        gyro: Option<GyroTrack>,
        image_width: usize,
        image_height: usize,
    ) -> Result<Self, FlowError> {
        mount.validate()?;
        Ok(Self {
            flow: CorrelationFlow::new(config, image_width, image_height)?,
            mount,
            gyro,
        })
    }

    /// The correlation flow inside.
    pub fn correlation_flow(&self) -> &CorrelationFlow {
        &self.flow
    }

    /// The correlation flow inside, to push frames whose rows are made
    /// with a rate from elsewhere ([`row_with_rate`](Self::row_with_rate)).
    pub fn correlation_flow_mut(&mut self) -> &mut CorrelationFlow {
        &mut self.flow
    }

    /// The output row of `frame` at `t` (s); `None` for the first frame.
    pub fn push(&mut self, t: f64, frame: &Frame<'_>) -> Result<Option<FlowRow>, FlowError> {
        Ok(self.flow.push(t, frame)?.map(|sample| self.row(&sample)))
    }

    /// Converts a sample to a row with this sensor's mounting and gyro.
    pub fn row(&self, sample: &FlowSample) -> FlowRow {
        let omega_b = self
            .gyro
            .as_ref()
            .and_then(|gyro| gyro.mean_rate(sample.t_previous, sample.t));
        self.row_with_rate(sample, omega_b.as_ref())
    }

    /// Converts a sample to a row, de-rotated with `omega_b`, the mean
    /// body rate over the frame interval (rad/s), if given.
    pub fn row_with_rate(&self, sample: &FlowSample, omega_b: Option<&Vector3<f64>>) -> FlowRow {
        let dt = sample.dt();
        let mount = &self.mount;
        FlowRow {
            t: sample.mid_time(),
            shift: sample.shift,
            psr: sample.psr,
            flow_b: mount.body_flow(sample.shift, dt, omega_b),
            derotated: omega_b.is_some(),
            rotation_scale: sample.rotation_scale.map(|rs| RotationScaleRow {
                rotation: rs.rotation,
                scale: rs.scale,
                psr: rs.psr,
                yaw_rate: mount.yaw_rate(rs.rotation, dt),
                vz_over_h: mount.vz_over_h(rs.scale, dt),
            }),
        }
    }
}
