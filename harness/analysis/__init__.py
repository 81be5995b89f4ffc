"""What a finished campaign's files turn into: statistics, figures, the report and the regression gate."""
