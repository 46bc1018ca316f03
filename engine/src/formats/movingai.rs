//! Moving AI grid benchmark maps (`.map`) and scenarios (`.scen`).
