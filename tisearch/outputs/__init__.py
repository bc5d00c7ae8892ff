"""What tisearch writes: results files, figures, the report, videos, and atomic writes."""
