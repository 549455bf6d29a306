filter:
  gate:
    uwb: 1.5
