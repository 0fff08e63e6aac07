# cleaner r3 breaks at 15 of the hospital's least-failure plan (the README's worked example)
- {at: 15, robot: r3, event: broken}
