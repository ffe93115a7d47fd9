//! Faults injected on purpose, for the tests of the checks that must catch
//! them: `PMSIM_INJECT_FAULT` names one. Not a setting: nothing a user
//! configures can produce these.
//!
//! * `pixel`: `pmsim run` writes pixel 0 of the image twice, which the
//!   `pixels_written_once` invariant must catch (exit code 8).
//! * `nan-pixel`: `pmsim run` makes pixel 1 (x 1, y 0) of the image NaN,
//!   which the `image_finite` invariant must catch (exit code 8).
//! * `stalling-controller`: the controller stops reading its inputs while a
//!   send is blocked, which deadlocks the chip through the loop controller
//!   -> ray caster -> photon gatherer -> controller; the deadlock detector
//!   must catch it (exit code 5).

/// The fault named by `PMSIM_INJECT_FAULT`, if it is `name`.
pub fn injected(name: &str) -> bool {
    std::env::var("PMSIM_INJECT_FAULT").is_ok_and(|v| v == name)
}
