"""Random-policy data: collection, datasets on disk, hindsight relabeling into training batches."""
