"""The Textual teaching console: drive the robot, choose features, watch boundaries arrive."""
