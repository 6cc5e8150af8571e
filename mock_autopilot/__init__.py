"""mock_autopilot package."""
