"""What a person reads: the run and campaign HTML reports, their figures, the Rerun recording."""
