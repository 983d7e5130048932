"""What users read: the success table (bench), training curves (plot), videos (render), reference-driver calibration."""
