//! Scenario configuration (placeholder)
