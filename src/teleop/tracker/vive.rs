//! A VIVE controller through OpenVR (feature `vive`): the right-hand
//! controller's pose in SteamVR's standing frame, its buttons and battery,
//! read at [`POLL_HZ`] on a thread of its own into a [`PoseSlot`], and its
//! button presses handed on as [`TrackerAction`]s. The only code that calls
//! OpenVR; the conversions it uses are `openvr_map`'s, tested without it.

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use openvr::{ApplicationType, TrackedControllerRole, TrackingUniverseOrigin};

use super::{openvr_map, ButtonEdges, PoseSlot, TrackerAction, TrackerSample};
use crate::clock::Clock;

/// How often the controller is read [Hz] (its own tracking runs faster).
pub const POLL_HZ: f64 = 90.0;

/// Read the right-hand controller into `slot`, timing each pose on
/// `clock`, and give each button press to `on_action` until it returns
/// false. Without SteamVR the slot records why (the Capture tab shows it)
/// and the thread ends.
pub fn spawn(
    slot: Arc<PoseSlot>,
    clock: Arc<dyn Clock>,
    mut on_action: impl FnMut(TrackerAction) -> bool + Send + 'static,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name("kata-vive".into())
        .spawn(move || {
            // SAFETY: OpenVR is initialised once, on this thread, and kata
            // submits no frames: no graphics API is shut down before the
            // context, which lives until this thread ends.
            let context = match unsafe { openvr::init(ApplicationType::Background) } {
                Ok(c) => c,
                Err(e) => {
                    slot.reject(format!("OpenVR did not start ({e:?}): is SteamVR running?"));
                    return;
                }
            };
            let system = match context.system() {
                Ok(s) => s,
                Err(e) => {
                    slot.reject(format!("OpenVR has no system interface ({e:?})"));
                    return;
                }
            };
            let mut edges = ButtonEdges::default();
            let period = Duration::from_secs_f64(1.0 / POLL_HZ);
            loop {
                let index = system
                    .tracked_device_index_for_controller_role(TrackedControllerRole::RightHand);
                if let Some(index) = index {
                    let poses = system
                        .device_to_absolute_tracking_pose(TrackingUniverseOrigin::Standing, 0.0);
                    let pose = poses
                        .get(index.0 as usize)
                        .filter(|p| p.pose_is_valid())
                        .and_then(|p| openvr_map::pose(p.device_to_absolute_tracking()));
                    if let Some(pose) = pose {
                        let buttons = system
                            .controller_state(index)
                            .map(|s| openvr_map::buttons(s.button_pressed));
                        let battery_fraction = system
                            .float_tracked_device_property(
                                index,
                                openvr::property::DeviceBatteryPercentage_Float,
                            )
                            .ok()
                            .map(f64::from);
                        slot.put(TrackerSample {
                            pose,
                            received_s: clock.now_s(),
                            buttons,
                            battery_fraction,
                        });
                        for a in buttons.map(|b| edges.update(b)).unwrap_or_default() {
                            if !on_action(a) {
                                return;
                            }
                        }
                    }
                }
                std::thread::sleep(period);
            }
        })
}
