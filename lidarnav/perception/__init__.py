"""Point-cloud perception: filters, ground segmentation, clustering, projections, deskew, features."""
